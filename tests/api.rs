//! The library API at the crate root: the same pixels as the internal pipeline bit for bit,
//! the same files as `specula render` byte for byte, a one-line error (not a panic) for
//! each kind of bad input, and comparisons that see a change.

use crate::common::temp_dir;
use crate::gltf_gen::{self, GenOptions, Shape};
use specula::{DebugView, IblSettings, Image, Prepared, RenderOptions, Scene, Tonemap, Vec3};
use std::path::Path;
use std::process::Command;

fn scene(name: &str, w: u32, h: u32) -> Scene {
    let mut s = specula::load(name).expect("built-in scene loads");
    s.image.width = w;
    s.image.height = h;
    s
}

fn bits(px: &[Vec3]) -> Vec<[u32; 3]> {
    px.iter()
        .map(|c| [c.x.to_bits(), c.y.to_bits(), c.z.to_bits()])
        .collect()
}

/// The internal pipeline the API must equal: `prepare_scene_light` → `render::render` →
/// `Frame::linear` / `resolve::resolve`.
fn internal(scene: &Scene, opts: RenderOptions) -> (Vec<Vec3>, Vec<u8>) {
    let prepared =
        specula::internals::env::prepare_scene_light(&scene.environment, &IblSettings::default())
            .unwrap();
    let light = prepared
        .as_ref()
        .map(|(ibl, _)| ibl as &dyn specula::internals::shade::ImageLight);
    let (w, h) = (scene.image.width, scene.image.height);
    let (frame, _) = specula::internals::render::render(scene, w, h, light, opts);
    let (exposure, tonemap) = if opts.debug.is_false_colour() {
        (0.0, Tonemap::None)
    } else {
        (scene.image.exposure, scene.image.tonemap)
    };
    (
        frame.linear(),
        specula::internals::resolve::resolve(&frame, exposure, tonemap),
    )
}

#[test]
fn linear_and_srgb_pixels_are_the_internal_pipelines_bit_for_bit() {
    let ssaa2 = RenderOptions {
        ssaa: 2,
        ..RenderOptions::default()
    };
    let normals = RenderOptions {
        debug: DebugView::Normals,
        ..RenderOptions::default()
    };
    // 130×70: three tile columns (the last partial) and two tile rows, so a tile-major /
    // row-major mix-up shows; `lights` has no image light, the others prepare one.
    for (name, opts) in [
        ("lights", RenderOptions::default()),
        ("spheres", RenderOptions::default()),
        ("textured", ssaa2),
        ("suzanne", normals),
        ("bunny", RenderOptions::NO_SKIPS),
    ] {
        let s = scene(name, 130, 70);
        let (lin, srgb) = internal(&s, opts);
        let prepared = Prepared::new(s).unwrap();
        let img = prepared.render(&opts).unwrap();
        assert_eq!((img.width(), img.height()), (130, 70));
        assert!(
            bits(img.linear()) == bits(&lin),
            "{name}: linear pixels differ"
        );
        assert!(img.to_srgb8() == srgb, "{name}: sRGB bytes differ");
        assert!(
            lin.iter().any(|c| c.max_element() > 0.0),
            "{name}: black image"
        );
        assert_eq!(img.pixel(129, 69), lin[130 * 70 - 1]);
        assert_eq!(img.pixel(65, 3), lin[3 * 130 + 65]);
        let st = img.stats().expect("a rendered image has stats");
        assert!(st.visible_pixels > 0, "{name}");
        // A second frame of the same preparation is the same frame.
        let again = prepared.render(&opts).unwrap();
        assert!(bits(again.linear()) == bits(&lin), "{name}: second frame");
    }
}

#[test]
fn render_size_renders_at_that_size_and_debug_views_skip_the_tone_curve() {
    let prepared = Prepared::new(scene("suzanne", 64, 36)).unwrap();
    let mut s = scene("suzanne", 96, 20);
    let img = prepared
        .render_size(96, 20, &RenderOptions::default())
        .unwrap();
    assert_eq!(
        (img.width(), img.height(), img.linear().len()),
        (96, 20, 1920)
    );
    assert!(bits(img.linear()) == bits(&internal(&s, RenderOptions::default()).0));
    assert_eq!(
        (img.exposure(), img.tonemap()),
        (s.image.exposure, s.image.tonemap)
    );
    let depth = RenderOptions {
        debug: DebugView::Depth,
        ..RenderOptions::default()
    };
    let img = prepared.render_size(96, 20, &depth).unwrap();
    assert_eq!((img.exposure(), img.tonemap()), (0.0, Tonemap::None));
    // The scene's exposure reaches the PNG bytes.
    s.image.exposure = 2.0;
    let bright = Prepared::new(s).unwrap();
    let a = bright.render(&RenderOptions::default()).unwrap();
    assert_eq!(a.exposure(), 2.0);
    let b = prepared
        .render_size(96, 20, &RenderOptions::default())
        .unwrap();
    assert!(bits(a.linear()) == bits(b.linear()));
    assert!(a.to_srgb8() != b.to_srgb8());
    assert!(a.with_tone_mapping(0.0, Tonemap::Aces).unwrap().to_srgb8() == b.to_srgb8());
}

fn cli_render(out: &Path, args: &[&str]) {
    let o = Command::new(env!("CARGO_BIN_EXE_specula"))
        .arg("render")
        .args(args)
        .args(["-q", "-o"])
        .arg(out)
        .output()
        .expect("run specula");
    assert!(
        o.status.success(),
        "specula render {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn written_files_are_the_clis_byte_for_byte() {
    let d = temp_dir("api_cli_bytes");
    let gltf = gltf_gen::write_textured_glb(
        &d,
        &GenOptions {
            name: "cube".into(),
            shape: Shape::Cube,
            camera: true,
            lights: true,
            ..GenOptions::default()
        },
    );
    let gltf = gltf.to_str().unwrap();
    // (scene, extension, CLI flags, the same as a change to the scene and options).
    type Case<'a> = (
        &'a str,
        &'a str,
        &'a [&'a str],
        fn(&mut Scene, &mut RenderOptions),
    );
    let cases: [Case; 7] = [
        ("lights", "png", &[], |_, _| {}),
        ("bunny", "png", &[], |_, _| {}),
        ("spheres", "exr", &[], |_, _| {}),
        ("textured", "png", &["--ssaa", "2"], |_, o| o.ssaa = 2),
        ("bunny", "png", &["--exposure", "1.25"], |s, _| {
            s.image.exposure = 1.25
        }),
        ("suzanne", "png", &["--debug", "normals"], |_, o| {
            o.debug = DebugView::Normals
        }),
        (gltf, "png", &["--no-skips"], |_, o| {
            *o = RenderOptions::NO_SKIPS
        }),
    ];
    for (i, (name, ext, flags, change)) in cases.into_iter().enumerate() {
        let cli = d.join(format!("cli{i}.{ext}"));
        let api = d.join(format!("api{i}.{ext}"));
        let mut args = vec![name, "--width", "130", "--height", "70"];
        args.extend_from_slice(flags);
        cli_render(&cli, &args);
        let mut s = scene(name, 130, 70);
        let mut opts = RenderOptions::default();
        change(&mut s, &mut opts);
        let img = Prepared::new(s).unwrap().render(&opts).unwrap();
        img.write(&api).unwrap();
        let (a, c) = (std::fs::read(&api).unwrap(), std::fs::read(&cli).unwrap());
        assert!(
            a == c,
            "{name} {flags:?} .{ext}: the API's file differs from the CLI's"
        );
    }
}

#[test]
fn written_files_read_back_as_written() {
    let d = temp_dir("api_read_back");
    let img = Prepared::new(scene("textured", 80, 45))
        .unwrap()
        .render(&RenderOptions::default())
        .unwrap();
    img.write(d.join("a.exr")).unwrap();
    let exr = Image::read(d.join("a.exr")).unwrap();
    assert_eq!((exr.width(), exr.height()), (80, 45));
    assert!(bits(exr.linear()) == bits(img.linear()));
    assert!(exr.stats().is_none());
    img.write(d.join("a.png")).unwrap();
    let png = Image::read(d.join("a.png")).unwrap();
    assert_eq!((png.exposure(), png.tonemap()), (0.0, Tonemap::None));
    assert!(png.to_srgb8() == img.to_srgb8());
    png.write(d.join("b.png")).unwrap();
    assert!(std::fs::read(d.join("b.png")).unwrap() == std::fs::read(d.join("a.png")).unwrap());
}

#[test]
fn compare_sees_no_error_in_an_image_and_its_copy_and_sees_a_change() {
    let img = Prepared::new(scene("lights", 64, 36))
        .unwrap()
        .render(&RenderOptions::default())
        .unwrap();
    let same = specula::compare(&img, &img.clone()).unwrap();
    assert_eq!((same.rmse, same.relmse, same.flip_mean), (0.0, 0.0, 0.0));
    assert_eq!(same.psnr, f64::INFINITY);
    let mut px = img.linear().to_vec();
    px[18 * 64 + 32] += Vec3::splat(2.0);
    let changed = Image::from_linear(64, 36, px).unwrap();
    let m = specula::compare(&img, &changed).unwrap();
    assert!(m.rmse > 0.0 && m.relmse > 0.0 && m.flip_mean > 0.0, "{m:?}");
    assert!(m.psnr.is_finite());
    // The same numbers as the internal metric.
    let (internal, _) =
        specula::internals::compare::compare(img.linear(), changed.linear(), 64, 36).unwrap();
    assert_eq!(m, internal);
}

/// `Err` with a one-line message containing `needle`.
#[track_caller]
fn assert_err<T: std::fmt::Debug>(r: specula::Result<T>, needle: &str) {
    let msg = r.expect_err("want an error").to_string();
    assert!(!msg.contains('\n'), "two lines: {msg}");
    assert!(msg.contains(needle), "{msg:?} lacks {needle:?}");
}

#[test]
fn bad_input_is_a_one_line_error_not_a_panic() {
    let d = temp_dir("api_errors");
    // Loading.
    assert_err(specula::load("no-such-scene"), "built-in");
    assert_err(specula::load(d.join("missing.toml")), "missing.toml");
    assert_err(specula::load(d.join("missing.glb")), "missing.glb");
    std::fs::write(d.join("bad.gltf"), "{ not json").unwrap();
    assert_err(specula::load(d.join("bad.gltf")), "bad.gltf");
    // Sizes and options.
    assert_err(Prepared::new(scene("lights", 0, 36)), "at least 1");
    assert_err(Prepared::new(scene("lights", 20000, 36)), "too large");
    let mut s = scene("lights", 64, 36);
    s.image.exposure = f32::NAN;
    assert_err(Prepared::new(s), "exposure");
    let bad_ibl = IblSettings {
        face_size: 3,
        ..IblSettings::default()
    };
    assert_err(
        Prepared::with_settings(scene("lights", 64, 36), &bad_ibl),
        "face_size",
    );
    let p = Prepared::new(scene("lights", 64, 36)).unwrap();
    let opts = RenderOptions::default();
    assert_err(p.render_size(0, 10, &opts), "at least 1");
    assert_err(p.render_size(10000, 10000, &opts), "too large");
    assert_err(p.render_size(u32::MAX, 1, &opts), "too large");
    for ssaa in [0, 5] {
        let o = RenderOptions { ssaa, ..opts };
        assert_err(p.render_size(8, 8, &o), "ssaa");
    }
    // A missing environment map.
    let mut s = scene("spheres", 64, 36);
    s.environment.source = specula::internals::scene::EnvSource::Map(d.join("gone.exr"));
    assert_err(Prepared::new(s), "gone.exr");
    // Scenes built by hand that the renderer could not index.
    let mut s = scene("lights", 64, 36);
    s.meshes[0].material = 99;
    assert_err(Prepared::new(s), "material 99");
    let mut s = scene("lights", 64, 36);
    s.meshes[0].indices.push([0, 1, u32::MAX]);
    assert_err(Prepared::new(s), "triangle index");
    let mut s = scene("lights", 64, 36);
    s.meshes[0].normals.pop();
    assert_err(Prepared::new(s), "normals");
    let mut s = scene("lights", 64, 36);
    s.camera.target = s.camera.eye;
    assert_err(Prepared::new(s), "camera");
    // Images, files and comparisons.
    let img = p.render(&opts).unwrap();
    assert_err(img.write(d.join("out.jpg")), "extension");
    assert_err(img.write(d.join("no/such/dir/out.png")), "does not exist");
    assert_err(
        img.clone().with_tone_mapping(f32::INFINITY, Tonemap::Aces),
        "finite",
    );
    assert_err(Image::from_linear(4, 4, vec![Vec3::ZERO; 15]), "4x4");
    assert_err(Image::from_linear(0, 0, Vec::new()), "at least 1");
    assert_err(Image::read(d.join("none.exr")), "none.exr");
    // Same pixel count, other shape: a size mismatch, not a comparison.
    let tall = p.render_size(36, 64, &opts).unwrap();
    assert_err(specula::compare(&img, &tall), "36x64");
    let nan = Image::from_linear(64, 36, vec![Vec3::NAN; 64 * 36]).unwrap();
    assert_err(specula::compare(&img, &nan), "non-finite");
}

#[test]
fn gltf_models_load_and_render() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus/gltf");
    for f in ["textured.gltf", "textured.glb"] {
        let s = specula::load(root.join(f)).unwrap();
        assert_eq!((s.image.width, s.image.height), (640, 360));
        let p = Prepared::new(s).unwrap();
        // No repairs of the model, and the bundled studio map is clean: no warning.
        let w = p.warnings();
        assert!(w.is_empty(), "{f}: {w:?}");
        let img = p.render_size(64, 36, &RenderOptions::default()).unwrap();
        let st = img.stats().unwrap();
        assert!(st.visible_pixels > 0, "{f}: the model is not in view");
    }
}
