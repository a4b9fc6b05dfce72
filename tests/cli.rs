//! The command line as a user meets it: success output, and one clear error line with
//! exit code 2 for each kind of bad input.

use crate::common::{assert_error, temp_dir};
use std::path::Path;
use std::process::{Command, Output};

fn specula(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_specula"))
        .args(args)
        .output()
        .expect("run specula")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn scene_with(dir: &Path, body: &str) -> String {
    let p = dir.join("scene.toml");
    std::fs::write(&p, body).expect("write scene");
    p.to_string_lossy().into_owned()
}

const CAMERA: &str = "[camera]\neye = [0.0, 0.0, 3.0]\ntarget = [0.0, 0.0, 0.0]\n";

#[test]
fn renders_a_builtin_to_png_and_exr() {
    let d = temp_dir("cli_render");
    for ext in ["png", "exr"] {
        let out = d.join(format!("lights.{ext}"));
        let o = specula(&[
            "render",
            "lights",
            "-o",
            out.to_str().unwrap(),
            "--width",
            "64",
            "--height",
            "36",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(
            text.contains("rendered 'lights' 64x36") && text.contains("setup+bin"),
            "{text}"
        );
        assert!(out.is_file());
    }
    let img = image::open(d.join("lights.png")).expect("png decodes");
    assert_eq!((img.width(), img.height()), (64, 36));
}

#[test]
fn repeat_prints_the_median() {
    let d = temp_dir("cli_repeat");
    let out = d.join("r.png");
    let o = specula(&[
        "render",
        "lights",
        "-o",
        out.to_str().unwrap(),
        "--width",
        "32",
        "--height",
        "32",
        "--repeat",
        "3",
        "--threads",
        "1",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("median"));
}

#[test]
fn help_lists_commands_and_flags() {
    let o = specula(&["--help"]);
    let t = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && t.contains("render") && t.contains("scenes"));
    let o = specula(&["render", "--help"]);
    let t = String::from_utf8_lossy(&o.stdout);
    for flag in ["--output", "--width", "--height", "--threads", "--repeat"] {
        assert!(t.contains(flag), "render --help lacks {flag}");
    }
    let o = specula(&["scenes"]);
    let t = String::from_utf8_lossy(&o.stdout);
    for b in specula::internals::scene::builtin::NAMES {
        assert!(t.contains(b), "scenes lacks {b}");
    }
}

#[test]
fn missing_scene_file() {
    let d = temp_dir("cli_missing");
    let p = d.join("nope.toml");
    let o = specula(&[
        "render",
        p.to_str().unwrap(),
        "-o",
        d.join("o.png").to_str().unwrap(),
    ]);
    assert_error(&o, &["nope.toml", "not found"]);
    assert!(!d.join("o.png").exists(), "nothing is written on error");
}

#[test]
fn directory_instead_of_file() {
    let d = temp_dir("cli_dir");
    let o = specula(&["render", d.to_str().unwrap()]);
    assert_error(&o, &["cli_dir", "directory"]);
}

#[test]
fn unknown_key_is_named() {
    let d = temp_dir("cli_unknown");
    let s = scene_with(
        &d,
        &format!("{CAMERA}[[material]]\nname = \"m\"\nroughnes = 0.5\n"),
    );
    let o = specula(&["render", &s]);
    assert_error(&o, &["scene.toml", "line 6", "roughnes"]);
}

#[test]
fn wrong_type_and_missing_material() {
    let d = temp_dir("cli_types");
    let s = scene_with(&d, &format!("{CAMERA}[image]\nwidth = \"wide\"\n"));
    assert_error(&specula(&["render", &s]), &["scene.toml", "line 5"]);
    let s = scene_with(
        &d,
        &format!("{CAMERA}[[mesh]]\nsphere = {{ radius = 1.0 }}\nmaterial = \"gold\"\n"),
    );
    assert_error(
        &specula(&["render", &s]),
        &["scene.toml", "material 'gold' is not defined"],
    );
}

#[test]
fn malformed_obj_names_the_obj() {
    let d = temp_dir("cli_obj");
    std::fs::write(d.join("bad.obj"), "v 0 0 0\nv 1 0 0\nv zero 1 0\nf 1 2 3\n").unwrap();
    let s = scene_with(&d, &format!("{CAMERA}[[mesh]]\nobj = \"bad.obj\"\n"));
    assert_error(&specula(&["render", &s]), &["bad.obj", "malformed OBJ"]);
    std::fs::write(d.join("idx.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n").unwrap();
    let s = scene_with(&d, &format!("{CAMERA}[[mesh]]\nobj = \"idx.obj\"\n"));
    assert_error(&specula(&["render", &s]), &["idx.obj"]);
}

#[test]
fn nan_vertices_are_dropped_counted_and_never_drawn() {
    let d = temp_dir("cli_nan");
    std::fs::write(
        d.join("nan.obj"),
        "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nv nan 0 0\nf 1 2 3\nf 1 3 4\nf 1 2 5\nf 5 3 4\n",
    )
    .unwrap();
    let s = scene_with(
        &d,
        &format!(
            "{CAMERA}[[mesh]]\nobj = \"nan.obj\"\n[[light]]\ntype = \"directional\"\ndirection = [0.0, 0.0, -1.0]\n"
        ),
    );
    let out = d.join("nan.exr");
    let o = specula(&[
        "render",
        &s,
        "-o",
        out.to_str().unwrap(),
        "--width",
        "48",
        "--height",
        "32",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("nan.obj") && err.contains("dropped 2 triangles"),
        "{err}"
    );
    let (w, h, px) = read_exr(&out);
    assert_eq!((w, h), (48, 32));
    assert!(px.iter().all(|c| c.is_finite()));
    assert!(px.iter().any(|c| c.x > 0.0), "the valid quad is drawn");
}

#[test]
fn zero_and_absurd_resolutions_are_refused() {
    let d = temp_dir("cli_size");
    let o = d.join("o.png");
    assert_error(
        &specula(&[
            "render",
            "lights",
            "-o",
            o.to_str().unwrap(),
            "--width",
            "0",
        ]),
        &["0x360", "at least 1"],
    );
    assert_error(
        &specula(&[
            "render",
            "lights",
            "-o",
            o.to_str().unwrap(),
            "--width",
            "100000",
            "--height",
            "100000",
        ]),
        &["100000x100000", "too large"],
    );
    assert!(!o.exists());
}

#[test]
fn bad_output_extension_and_unknown_builtin() {
    assert_error(
        &specula(&["render", "lights", "-o", "x.jpg"]),
        &["x.jpg", ".png or .exr"],
    );
    assert_error(
        &specula(&["render", "nosuchscene"]),
        &["nosuchscene", "built-in"],
    );
}

/// Read an RGB(A) f32 EXR (row-major).
pub fn read_exr(path: &Path) -> (usize, usize, Vec<glam::Vec3>) {
    use exr::prelude::*;
    let img = read_first_rgba_layer_from_file(
        path,
        |res, _| {
            (
                res.width(),
                vec![glam::Vec3::ZERO; res.width() * res.height()],
            )
        },
        |(w, px), pos, (r, g, b, _a): (f32, f32, f32, f32)| {
            px[pos.y() * *w + pos.x()] = glam::Vec3::new(r, g, b)
        },
    )
    .expect("exr reads");
    let size = img.layer_data.size;
    (
        size.width(),
        size.height(),
        img.layer_data.channel_data.pixels.1,
    )
}

#[test]
fn reference_to_a_noise_target_writes_a_png() {
    let d = temp_dir("cli_reference_png");
    let r = d.join("ref.png");
    let o = specula(&[
        "reference",
        "spheres",
        "--width",
        "32",
        "--height",
        "18",
        "--noise",
        "0.2",
        "-q",
        "-o",
        r.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("(target 0.2)"));
    let (w, h, px, _) = specula::internals::output::read_image(&r).unwrap();
    assert_eq!((w, h), (32, 18));
    assert!(px.iter().any(|p| p.max_element() > 0.05), "a visible image");
    let noise = std::fs::read_to_string(d.join("ref.noise.json")).unwrap();
    assert!(noise.contains("\"noise_target\": 2e-1"), "{noise}");
    assert_error(
        &specula(&["reference", "lights", "--noise", "0"]),
        &["--noise"],
    );
    assert_error(
        &specula(&["reference", "lights", "-o", "x.jpg"]),
        &["x.jpg"],
    );
}

#[test]
fn reference_and_compare_round_trip() {
    let d = temp_dir("cli_reference");
    let r = d.join("ref.exr");
    let t = d.join("test.exr");
    let size = ["--width", "48", "--height", "27"];
    let o = specula(
        &[
            &[
                "reference",
                "lights",
                "--spp",
                "4",
                "-q",
                "-o",
                r.to_str().unwrap(),
            ],
            &size[..],
        ]
        .concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("4 spp"));
    let noise = std::fs::read_to_string(d.join("ref.noise.json")).expect("noise estimate written");
    assert!(noise.contains("mean_rel_std_error"), "{noise}");
    let o = specula(
        &[
            &["render", "lights", "-q", "-o", t.to_str().unwrap()],
            &size[..],
        ]
        .concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let heat = d.join("heat.png");
    let o = specula(&[
        "compare",
        r.to_str().unwrap(),
        t.to_str().unwrap(),
        "--json",
        "--heatmap",
        heat.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let json = String::from_utf8_lossy(&o.stdout);
    assert!(
        json.contains("\"flip_mean\"") && json.contains("\"rmse\""),
        "{json}"
    );
    assert!(heat.is_file());
    // Same image against itself: zero error.
    let o = specula(&["compare", t.to_str().unwrap(), t.to_str().unwrap()]);
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("RMSE 0"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    // Different sizes: one clear error.
    let small = d.join("small.exr");
    let o = specula(&[
        "render",
        "lights",
        "-q",
        "-o",
        small.to_str().unwrap(),
        "--width",
        "20",
        "--height",
        "10",
    ]);
    assert!(o.status.success());
    assert_error(
        &specula(&["compare", r.to_str().unwrap(), small.to_str().unwrap()]),
        &["small.exr", "20x10", "48x27"],
    );
    assert_error(&specula(&["reference", "lights", "--spp", "0"]), &["--spp"]);
    assert_error(
        &specula(&["render", "lights", "--threads", "0"]),
        &["--threads"],
    );
    assert_error(
        &specula(&["render", "lights", "--repeat", "0"]),
        &["--repeat"],
    );
}

#[test]
fn empty_and_truncated_files() {
    let d = temp_dir("cli_truncated");
    // Empty scene: the missing table is named.
    let s = scene_with(&d, "");
    assert_error(&specula(&["render", &s]), &["scene.toml", "camera"]);
    // A truncated HDR and EXR environment map.
    let exr = std::fs::read(specula::internals::assets::root().join("env/studio.exr")).unwrap();
    std::fs::write(d.join("cut.exr"), &exr[..exr.len() / 3]).unwrap();
    std::fs::write(
        d.join("cut.hdr"),
        b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 16 +X 32\n\x02\x02",
    )
    .unwrap();
    for map in ["cut.exr", "cut.hdr"] {
        let s = scene_with(&d, &format!("{CAMERA}[environment]\nmap = \"{map}\"\n"));
        assert_error(
            &specula(&["render", &s, "-o", d.join("o.png").to_str().unwrap()]),
            &[map],
        );
    }
    // A truncated PNG given to compare.
    let good = d.join("good.png");
    let o = specula(&[
        "render",
        "lights",
        "-q",
        "-o",
        good.to_str().unwrap(),
        "--width",
        "16",
        "--height",
        "8",
    ]);
    assert!(o.status.success());
    let png = std::fs::read(&good).unwrap();
    std::fs::write(d.join("cut.png"), &png[..png.len() / 2]).unwrap();
    assert_error(
        &specula(&[
            "compare",
            good.to_str().unwrap(),
            d.join("cut.png").to_str().unwrap(),
        ]),
        &["cut.png"],
    );
    assert!(!d.join("o.png").exists());
}

#[test]
fn obj_polygons_are_triangulated_and_missing_normals_generated() {
    let d = temp_dir("cli_obj_quads");
    // A quad and a pentagon, no normals.
    std::fs::write(
        d.join("poly.obj"),
        "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nv 0 2 0\nf 1 2 3 4\nf 4 3 5\n",
    )
    .unwrap();
    let (mesh, warnings) = specula::internals::scene::obj::load(&d.join("poly.obj")).unwrap();
    assert_eq!(mesh.indices.len(), 3, "quad → 2 triangles, triangle → 1");
    assert!(warnings.is_empty(), "{warnings:?}");
    for n in &mesh.normals {
        assert!(
            (*n - glam::Vec3::Z).length() < 1e-6,
            "generated normal {n:?}"
        );
    }
}

#[test]
fn negative_sizes_and_bad_cameras_are_refused() {
    let d = temp_dir("cli_negative");
    let cases = [
        ("[[mesh]]\nsphere = { radius = -1.0 }\n", "radius"),
        ("[[mesh]]\nplane = { size = [2.0, -1.0] }\n", "plane size"),
        (
            "[[mesh]]\nsphere = { radius = 1.0 }\nscale = 0.0\n",
            "scale",
        ),
        ("[image]\nwidth = -5\n", "line 5"),
        (
            "[[light]]\ntype = \"spot\"\nposition = [0.0, 1.0, 0.0]\ndirection = [0.0, -1.0, 0.0]\nouter_angle = 120.0\n",
            "outer_angle",
        ),
        ("[[light]]\ntype = \"laser\"\n", "unknown type 'laser'"),
        ("[[material]]\nname = \"m\"\nroughness = 1.5\n", "[0, 1]"),
        (
            "[[material]]\nname = \"m\"\nbase_color = [-1.0, 0.0, 0.0]\n",
            "negative",
        ),
        (
            "[[light]]\ntype = \"directional\"\ndirection = [0.0, -1.0, 0.0]\nposition = [0.0, 1.0, 0.0]\n",
            "does not apply",
        ),
    ];
    for (body, needle) in cases {
        let s = scene_with(&d, &format!("{CAMERA}{body}"));
        assert_error(&specula(&["render", &s]), &["scene.toml", needle]);
    }
    let s = scene_with(
        &d,
        "[camera]\neye = [0.0, 3.0, 0.0]\ntarget = [0.0, 0.0, 0.0]\nup = [0.0, 1.0, 0.0]\n",
    );
    assert_error(&specula(&["render", &s]), &["scene.toml", "parallel"]);
    let s = scene_with(
        &d,
        "[camera]\neye = [0.0, 0.0, 3.0]\ntarget = [0.0, 0.0, 0.0]\nfov_y = 180.0\n",
    );
    assert_error(&specula(&["render", &s]), &["scene.toml", "fov_y"]);
    let s = scene_with(
        &d,
        "[camera]\neye = [1.0, 2.0, 3.0]\ntarget = [1.0, 2.0, 3.0]\n",
    );
    assert_error(&specula(&["render", &s]), &["scene.toml", "same point"]);
}

#[test]
fn the_stress_scene_renders_clean() {
    let d = temp_dir("cli_stress");
    let out = d.join("stress.exr");
    let o = specula(&[
        "render",
        "stress",
        "-o",
        out.to_str().unwrap(),
        "--width",
        "96",
        "--height",
        "54",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (_, _, px) = read_exr(&out);
    assert!(px.iter().all(|c| c.is_finite() && c.min_element() >= 0.0));
    // The reference renderer under the same stress.
    let r = d.join("stress-ref.exr");
    let o = specula(&[
        "reference",
        "stress",
        "-q",
        "--spp",
        "4",
        "-o",
        r.to_str().unwrap(),
        "--width",
        "48",
        "--height",
        "27",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (_, _, px) = read_exr(&r);
    assert!(px.iter().all(|c| c.is_finite() && c.min_element() >= 0.0));
}

#[test]
fn the_stage_report_has_its_lines_in_order() {
    let d = temp_dir("cli_report");
    let out = d.join("r.png");
    let o = specula(&[
        "render",
        "lights",
        "-o",
        out.to_str().unwrap(),
        "--width",
        "32",
        "--height",
        "18",
        "--repeat",
        "2",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    let lines: Vec<&str> = text.lines().collect();
    let starts = [
        "rendered 'lights' 32x18: ",
        "  load       ",
        "  prepare    skipped (no environment light or background)",
        "  transform  ",
        "  setup+bin  ",
        // Shadows are on by default: the pass's time and counters (`--shadows off`: skipped).
        "  shadows    ",
        // Occlusion is off by default: the line says it was skipped.
        "  occlusion  skipped",
        "  tiles      ",
        "  shading    ",
        "  skips      shader variant '",
        "  resolve    ",
        "  write      ",
        "  frame      median ",
    ];
    assert_eq!(lines.len(), starts.len(), "{text}");
    for (l, s) in lines.iter().zip(starts) {
        assert!(l.starts_with(s), "{l:?} does not start with {s:?}\n{text}");
    }
    assert!(
        lines[lines.len() - 1].contains(" of 2 runs (min ") && text.ends_with(" ms)\n"),
        "{text:?}"
    );
}

#[test]
fn option_values_keep_their_spellings() {
    let d = temp_dir("cli_values");
    let out = d.join("v.png");
    let out = out.to_str().unwrap();
    let small = ["--width", "16", "--height", "9", "-q", "-o", out];
    let mut runs: Vec<Vec<&str>> = [
        "off",
        "normals",
        "base-color",
        "roughness",
        "metallic",
        "depth",
        "overdraw",
        "tiles",
    ]
    .iter()
    .map(|v| vec!["--debug", v])
    .collect();
    runs.extend([
        vec!["--backend", "cpu"],
        vec!["--ibl-diffuse", "sh9", "--ibl-multiscatter", "on"],
        vec!["--ibl-diffuse", "cubemap", "--ibl-multiscatter", "off"],
    ]);
    for r in &runs {
        let args: Vec<&str> = ["render", "lights"]
            .iter()
            .chain(&small)
            .chain(r)
            .copied()
            .collect();
        let o = specula(&args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    }
    let exr = d.join("v.exr");
    for vis in ["on", "off"] {
        let o = specula(&[
            "reference",
            "lights",
            "-q",
            "--spp",
            "1",
            "--width",
            "8",
            "--height",
            "8",
            "--visibility",
            vis,
            "-o",
            exr.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let t = String::from_utf8_lossy(&o.stdout);
        assert!(t.contains(&format!("visibility {vis}:")), "{t}");
    }
    let o = specula(&["render", "lights", "--debug", "Normals"]);
    assert_error(&o, &["'Normals'", "--debug"]);
    assert!(
        stderr(&o).contains(
            "[possible values: off, normals, base-color, roughness, metallic, depth, overdraw, tiles]"
        ),
        "{}",
        stderr(&o)
    );
    for (flag, bad, values) in [
        ("--backend", "gpu", "[possible values: cpu, wgpu]"),
        ("--ibl-diffuse", "sh", "[possible values: sh9, cubemap]"),
        ("--ibl-multiscatter", "yes", "[possible values: on, off]"),
    ] {
        let o = specula(&["render", "lights", flag, bad]);
        assert_error(&o, &[bad, flag]);
        assert!(stderr(&o).contains(values), "{}", stderr(&o));
    }
    let o = specula(&["reference", "lights", "--visibility", "maybe"]);
    assert_error(&o, &["'maybe'", "--visibility"]);
    assert!(stderr(&o).contains("[possible values: on, off]"));
}

#[test]
fn geometry_term_from_the_flag_and_the_scene_file() {
    let d = temp_dir("cli_geometry");
    let exr = |name: &str| d.join(format!("{name}.exr"));
    let small = ["--width", "24", "--height", "16", "-q"];
    let render = |extra: &[&str], out: &Path| {
        let mut args = vec!["render", "lights", "-o", out.to_str().unwrap()];
        args.extend(small);
        args.extend(extra);
        let o = specula(&args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        read_exr(out).2
    };
    let default = render(&[], &exr("default"));
    assert_eq!(
        render(&["--geometry", "schlick-ggx"], &exr("schlick")),
        default
    );
    let smith = render(&["--geometry", "smith"], &exr("smith"));
    let correlated = render(&["--geometry", "smith-correlated"], &exr("correlated"));
    assert!(
        smith != default && correlated != smith,
        "each term changes the image"
    );
    // The reference takes it too, and says which one it used.
    let o = specula(&[
        "reference",
        "lights",
        "--spp",
        "1",
        "--width",
        "8",
        "--height",
        "8",
        "-q",
        "--geometry",
        "smith-correlated",
        "-o",
        exr("ref").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("geometry smith-correlated, visibility on:")
    );
    // TOML `[render] geometry`, overridden by the flag.
    let s = scene_with(
        &d,
        &format!(
            "{CAMERA}[render]\ngeometry = \"smith\"\n[[mesh]]\nsphere = {{ radius = 1.0 }}\n[[light]]\ntype = \"directional\"\ndirection = [-1.0, -1.0, -1.0]\n"
        ),
    );
    let run = |extra: &[&str], out: &Path| {
        let mut args = vec!["render", &s, "-o", out.to_str().unwrap()];
        args.extend(small);
        args.extend(extra);
        let o = specula(&args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        read_exr(out).2
    };
    let file = run(&[], &exr("file"));
    assert_eq!(run(&["--geometry", "smith"], &exr("file-smith")), file);
    assert_ne!(
        run(&["--geometry", "schlick-ggx"], &exr("file-schlick")),
        file
    );
    // Bad values: one line, exit 2.
    let o = specula(&["render", "lights", "--geometry", "ggx"]);
    assert_error(&o, &["'ggx'", "--geometry"]);
    assert!(
        stderr(&o).contains("[possible values: schlick-ggx, smith, smith-correlated]"),
        "{}",
        stderr(&o)
    );
    let o = specula(&["reference", "lights", "--geometry", "Smith"]);
    assert_error(&o, &["'Smith'", "--geometry"]);
    let s = scene_with(&d, &format!("{CAMERA}[render]\ngeometry = \"exact\"\n"));
    assert_error(
        &specula(&["render", &s]),
        &[
            "scene.toml",
            "line 5",
            "unknown geometry 'exact'",
            "smith-correlated",
        ],
    );
    let s = scene_with(&d, &format!("{CAMERA}[render]\ngeometri = \"smith\"\n"));
    assert_error(
        &specula(&["render", &s]),
        &["scene.toml", "line 5", "geometri"],
    );
    let s = scene_with(&d, &format!("{CAMERA}[render]\ngeometry = 1\n"));
    assert_error(&specula(&["render", &s]), &["scene.toml", "line 5"]);
}

#[test]
fn ibl_direction_from_the_flag_and_the_scene_file() {
    let d = temp_dir("cli_ibl_direction");
    let exr = |name: &str| d.join(format!("{name}.exr"));
    let map = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/env/studio.exr");
    // A rough metal sphere under `studio`: the two lookup directions read different texels.
    let body = |render: &str| {
        format!(
            "{CAMERA}[environment]\nmap = {:?}\n{render}[[material]]\nname = \"m\"\nmetallic = 1.0\nroughness = 0.6\n[[mesh]]\nsphere = {{ radius = 1.0 }}\nmaterial = \"m\"\n",
            map.to_string_lossy()
        )
    };
    let run = |scene: &str, extra: &[&str], out: &Path| {
        let mut args = vec!["render", scene, "-o", out.to_str().unwrap()];
        args.extend(["--width", "24", "--height", "16", "-q"]);
        args.extend(extra);
        let o = specula(&args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        read_exr(out).2
    };
    let plain = scene_with(&d, &body(""));
    let default = run(&plain, &[], &exr("default"));
    assert_eq!(
        run(&plain, &["--ibl-direction", "dominant"], &exr("dom")),
        default
    );
    let reflect = run(&plain, &["--ibl-direction", "reflect"], &exr("refl"));
    assert_ne!(reflect, default, "the direction changes the image");
    let p = d.join("reflect.toml");
    std::fs::write(&p, body("[render]\nibl_direction = \"reflect\"\n")).unwrap();
    let file = p.to_string_lossy().into_owned();
    assert_eq!(run(&file, &[], &exr("file")), reflect);
    assert_eq!(
        run(&file, &["--ibl-direction", "dominant"], &exr("file-dom")),
        default
    );
    // Bad values: one line naming the flag or the file and line.
    let o = specula(&["render", "lights", "--ibl-direction", "mirror"]);
    assert_error(&o, &["'mirror'", "--ibl-direction"]);
    assert!(stderr(&o).contains("[possible values: reflect, dominant, centroid]"));
    let s = scene_with(
        &d,
        &format!("{CAMERA}[render]\nibl_direction = \"mirror\"\n"),
    );
    assert_error(
        &specula(&["render", &s]),
        &[
            "scene.toml",
            "line 5",
            "unknown ibl_direction 'mirror'",
            "dominant",
        ],
    );
}

#[test]
fn quality_default_is_bit_identical_and_bad_values_are_named() {
    let d = temp_dir("cli_quality");
    let render = |extra: &[&str], name: &str| {
        let out = d.join(name);
        let mut args = vec![
            "render",
            "spheres",
            "-q",
            "--width",
            "48",
            "--height",
            "27",
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = specula(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        std::fs::read(out).unwrap()
    };
    let plain = render(&[], "plain.exr");
    assert_eq!(plain, render(&["--quality", "default"], "default.exr"));
    // `high` is `--ibl fis:8`, and an explicit flag overrides the preset.
    let high = render(&["--quality", "high"], "high.exr");
    assert_eq!(high, render(&["--ibl", "fis:8"], "fis8.exr"));
    assert_ne!(high, plain);
    assert_eq!(
        plain,
        render(&["--quality", "high", "--ibl", "fast"], "high_fast.exr")
    );
    let o = specula(&["render", "spheres", "--quality", "ultra"]);
    assert_error(&o, &["ultra"]);
    let bad = scene_with(&d, &format!("{CAMERA}[render]\nquality = \"ultra\"\n"));
    let o = specula(&["render", &bad, "-o", d.join("x.png").to_str().unwrap()]);
    assert_error(&o, &["ultra", "scene.toml"]);
}
