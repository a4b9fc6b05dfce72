//! Shadow maps (src/shadow): the off switch changes no pixel, shadows land where geometry
//! says they must (and nowhere else: the acne test), the 8-lane lookup agrees with its
//! scalar twin, and the nasty light placements render clean.

use crate::common::{Rng, builtin, temp_dir};
use glam::Vec3;
use specula::internals::render::{RenderOptions, render};
use specula::internals::scene::{self, LightKind, Scene};
use specula::internals::shadow;
use specula::internals::simd::V3x8;

/// A floor (mesh 0, 2 triangles) and a unit sphere resting on it at the origin, seen from
/// the front and above, lit by `light` (TOML), no environment.
fn floor_and_sphere(test: &str, light: &str, w: u32, h: u32) -> Scene {
    floor_and_sphere_of(test, light, w, h, (64, 32))
}

/// [`floor_and_sphere`] with a sphere of (segments, rings).
fn floor_and_sphere_of(test: &str, light: &str, w: u32, h: u32, sr: (u32, u32)) -> Scene {
    let (seg, rings) = sr;
    let dir = temp_dir(test);
    let p = dir.join("s.toml");
    std::fs::write(
        &p,
        format!(
            r#"
[camera]
eye = [0.0, 4.0, 7.0]
target = [0.0, 0.0, 0.0]
fov_y = 50.0
[image]
width = {w}
height = {h}
[render]
shadows = "on"
[[material]]
name = "m"
base_color = [0.7, 0.7, 0.7]
roughness = 0.9
[[mesh]]
plane = {{ size = [12.0, 12.0] }}
material = "m"
[[mesh]]
sphere = {{ radius = 1.0, segments = {seg}, rings = {rings} }}
material = "m"
translate = [0.0, 1.0, 0.0]
{light}
"#
        ),
    )
    .unwrap();
    scene::load(p.to_str().unwrap()).expect("test scene loads")
}

/// Where the camera ray through pixel (x, y) meets the floor y = 0.
fn floor_point(s: &Scene, w: u32, h: u32, x: u32, y: u32) -> Option<Vec3> {
    let cam = &s.camera;
    let (r, u, b) = cam.basis();
    let t = (cam.fov_y.to_radians() * 0.5).tan();
    let nx = (2.0 * (x as f32 + 0.5) / w as f32 - 1.0) * t * w as f32 / h as f32;
    let ny = (1.0 - 2.0 * (y as f32 + 0.5) / h as f32) * t;
    let d = -b + r * nx + u * ny;
    (d.y < 0.0).then(|| cam.eye + d * (-cam.eye.y / d.y))
}

/// How far the segment from `p` to the light misses the unit sphere at (0, 1, 0), in
/// sphere radii (< 1: blocked).
fn miss_distance(light: &LightKind, p: Vec3) -> f32 {
    let c = Vec3::new(0.0, 1.0, 0.0);
    let (dir, len) = match *light {
        LightKind::Directional { direction } => (-direction.normalize(), f32::INFINITY),
        LightKind::Point { position, .. } | LightKind::Spot { position, .. } => {
            ((position - p).normalize(), (position - p).length())
        }
    };
    let t = (c - p).dot(dir).clamp(0.0, len);
    (p + dir * t - c).length()
}

/// Fractions of floor pixels (seen directly, lit with shadows off) that are (wrongly
/// shadowed, wrongly lit): lit means the light's segment misses the sphere by > 8% of its
/// radius, shadowed that it passes within 80% of it (between: the penumbra band of a
/// filtered edge, not judged).
fn acne(test: &str, light: &str) -> (f64, f64, usize) {
    acne_of(test, light, (64, 32))
}

/// [`acne`] with a sphere of (segments, rings).
fn acne_of(test: &str, light: &str, sr: (u32, u32)) -> (f64, f64, usize) {
    // 640×400: the maps follow the image's texel density (2 pixels per texel), so the
    // judged bands, fixed in world units, need an image whose maps are about as fine as
    // the 512-texel ones these tests were set on (at 160×100 the density gives 128–192
    // texels, whose biases of a few texels detach 8% of the 45° sun's shadow).
    let (w, h) = (640, 400);
    let mut s = floor_and_sphere_of(test, light, w, h, sr);
    let kind = s.lights[0].kind;
    let (on, st) = render(&s, w, h, None, RenderOptions::default());
    assert_eq!(st.shadows_skipped, 0, "{test}: the shadow pass ran");
    s.shadows = false;
    let (off, _) = render(&s, w, h, None, RenderOptions::default());
    let (mut lit, mut wrong_dark, mut dark, mut wrong_lit) = (0usize, 0usize, 0usize, 0usize);
    for y in 0..h {
        for x in 0..w {
            if on.id(x, y) >= 2 {
                continue; // not the floor
            }
            let Some(p) = floor_point(&s, w, h, x, y) else {
                continue;
            };
            let base = off.pixel(x, y).max_element();
            if base < 1e-4 {
                continue; // the light does not reach it anyway
            }
            let v = on.pixel(x, y).max_element();
            let miss = miss_distance(&kind, p);
            if miss > 1.08 {
                lit += 1;
                wrong_dark += (v < 0.99 * base) as usize;
            } else if miss < 0.8 {
                dark += 1;
                wrong_lit += (v > 0.05 * base) as usize;
            }
        }
    }
    (
        wrong_dark as f64 / lit.max(1) as f64,
        wrong_lit as f64 / dark.max(1) as f64,
        dark,
    )
}

#[test]
fn shadows_off_or_no_casting_light_is_the_unshadowed_image() {
    // The skip path (no light casts) and the off switch both leave the shader's light loop
    // exactly as it is without shadows: equal bits, and the stage report counts the skip.
    let (w, h) = (96, 54);
    let mut s = builtin("shadows", w, h);
    s.shadows = false;
    let (off, st) = render(&s, w, h, None, RenderOptions::default());
    assert_eq!(st.shadows_skipped, 1);
    s.shadows = true;
    for l in &mut s.lights {
        l.cast_shadows = false;
    }
    let (none, st) = render(&s, w, h, None, RenderOptions::default());
    assert_eq!(st.shadows_skipped, 1);
    assert!(off.linear() == none.linear(), "skipped pass changed pixels");
    // And shadows on does change the image (the test can fail).
    for l in &mut s.lights {
        l.cast_shadows = true;
    }
    let (on, st) = render(&s, w, h, None, RenderOptions::default());
    assert_eq!(st.shadows_skipped, 0);
    assert!(
        st.shadow.maps == 8,
        "sun 1 + spot 1 + point 6: {}",
        st.shadow.maps
    );
    assert!(on.linear() != off.linear());
}

#[test]
fn shadowed_image_is_the_same_with_skips_off_and_one_thread() {
    let (w, h) = (96, 54);
    let s = builtin("shadows", w, h);
    let (a, _) = render(&s, w, h, None, RenderOptions::ALL_SKIPS);
    let (b, _) = render(&s, w, h, None, RenderOptions::NO_SKIPS);
    assert!(a.linear() == b.linear(), "skips changed a shadowed pixel");
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let (c, _) = pool.install(|| render(&s, w, h, None, RenderOptions::ALL_SKIPS));
    assert!(
        a.linear() == c.linear(),
        "1 thread changed a shadowed pixel"
    );
}

#[test]
fn no_acne_and_no_detached_shadows() {
    // Thresholds: measured (640×400, density-sized maps, 2026-12-18) wrongly shadowed lit
    // floor: 0 for the sun overhead and at 45°, 0.0004 grazing at 7°, 0 for the point
    // light, 0.0044 for the spot (its PCF penumbra reaches past the judged band); wrongly
    // lit shadow: 0 everywhere. Before (160×100, 512-texel sun and spot maps, 256-texel
    // cube faces): 0, 0, 0, 0, 0.0055 and 0; with 256-texel maps the grazing sun gave
    // 0.0069 and the spot 0.0115. 1% allows the penumbra; acne bands darken tens of
    // percent of the floor.
    let cases = [
        (
            "sun_overhead",
            "[[light]]\ntype = \"directional\"\ndirection = [0.0, -1.0, 0.0]\nintensity = 3.0",
        ),
        (
            "sun_45",
            "[[light]]\ntype = \"directional\"\ndirection = [-1.0, -1.0, 0.3]\nintensity = 3.0",
        ),
        (
            "sun_grazing",
            "[[light]]\ntype = \"directional\"\ndirection = [-1.0, -0.12, -0.2]\nintensity = 3.0",
        ),
        (
            "spot",
            "[[light]]\ntype = \"spot\"\nposition = [2.0, 5.0, 1.0]\ndirection = [-2.0, -5.0, -1.0]\nintensity = 60.0\nouter_angle = 50.0",
        ),
        (
            "point",
            "[[light]]\ntype = \"point\"\nposition = [-2.0, 3.5, 0.5]\nintensity = 30.0",
        ),
    ];
    for (name, light) in cases {
        let (dark, lit, n) = acne(&format!("acne_{name}"), light);
        eprintln!(
            "{name}: {:.4} of lit floor wrongly shadowed, {:.4} of shadow wrongly lit ({n} shadow px)",
            dark, lit
        );
        assert!(n > 20, "{name}: the shadow is on screen ({n} px)");
        assert!(dark <= 0.01, "{name}: acne {dark}");
        assert!(lit <= 0.01, "{name}: detached/missing shadow {lit}");
    }
}

#[test]
fn lookup_lanes_match_the_scalar_twin() {
    // `shadows`: soft lights (PCSS, coarse-block early-out); `spheres`: hard lights (the
    // 5×5 window early-out, which the scalar twin does not take: it always filters).
    lanes_match_the_scalar_twin(
        "shadows",
        (Vec3::new(-3.0, 0.0, -3.0), Vec3::new(3.0, 1.5, 3.0)),
    );
    lanes_match_the_scalar_twin(
        "spheres",
        (Vec3::new(-7.0, -5.5, -0.8), Vec3::new(7.0, 5.5, 0.8)),
    );
}

fn lanes_match_the_scalar_twin(name: &str, (lo, hi): (Vec3, Vec3)) {
    let (w, h) = (160, 90);
    let s = builtin(name, w, h);
    let sh = shadow::prepare(&s, w, h).expect("the scene casts");
    let mut rng = Rng(7);
    let mut worst = 0.0f32;
    let mut differ = 0;
    let mut total = 0;
    for _ in 0..400 {
        let pts: [Vec3; 8] = std::array::from_fn(|_| {
            Vec3::new(
                rng.range(lo.x, hi.x),
                rng.range(lo.y, hi.y),
                rng.range(lo.z, hi.z),
            )
        });
        let n = Vec3::new(rng.range(-0.3, 0.3), 1.0, rng.range(-0.3, 0.3)).normalize();
        let (x, y) = ((rng.f32() * 150.0) as u32 & !7, (rng.f32() * 90.0) as u32);
        for (li, light) in s.lights.iter().enumerate() {
            let ls: [Vec3; 8] = std::array::from_fn(|i| match light.kind {
                LightKind::Directional { direction } => -direction.normalize(),
                LightKind::Point { position, .. } | LightKind::Spot { position, .. } => {
                    (position - pts[i]).normalize()
                }
            });
            let v8 = sh.visibility8(
                li,
                V3x8::from_lanes(pts),
                V3x8::splat(n),
                V3x8::from_lanes(ls),
                x,
                y,
            );
            for i in 0..8 {
                let s1 = sh.visibility(li, pts[i], n, ls[i], x + i as u32, y);
                let d = (v8.to_array()[i] - s1).abs();
                worst = worst.max(d);
                differ += (d > 0.0) as usize;
                total += 1;
                assert!((0.0..=1.0).contains(&s1));
            }
        }
    }
    // The twins round the projection differently (fused multiply-adds): a tap exactly at a
    // texel or depth boundary may flip, 1/16 each; measured: worst 0.0625, < 1% of lanes.
    eprintln!("{name}: worst lane difference {worst}, {differ} of {total} lanes differ");
    assert!(worst <= 0.126, "{name}: worst lane difference {worst}");
    assert!(
        differ * 50 <= total,
        "{name}: {differ} of {total} lanes differ"
    );
}

#[test]
fn nasty_lights_render_clean() {
    // Lights inside the sphere, at the camera, grazing, zero and huge radii: no NaN, no
    // panic, the image finite.
    let cases = [
        "[[light]]\ntype = \"point\"\nposition = [0.0, 1.0, 0.0]\nintensity = 5.0\nradius = 0.5",
        "[[light]]\ntype = \"point\"\nposition = [0.0, 4.0, 7.0]\nintensity = 50.0",
        "[[light]]\ntype = \"spot\"\nposition = [0.0, 4.0, 7.0]\ndirection = [0.0, -4.0, -7.0]\nintensity = 50.0\nradius = 1e6",
        "[[light]]\ntype = \"spot\"\nposition = [0.0, 1.0, 0.0]\ndirection = [0.0, -1.0, 0.0]\nouter_angle = 90.0\nradius = 0.0",
        "[[light]]\ntype = \"directional\"\ndirection = [1.0, -0.0001, 0.0]\nangular_diameter = 90.0",
        "[[light]]\ntype = \"directional\"\ndirection = [0.0, 1.0, 0.0]\nangular_diameter = 0.0",
        "[[light]]\ntype = \"point\"\nposition = [0.0, 0.0, 0.0]\nintensity = 1e30\nradius = 1e-30",
    ];
    for (i, light) in cases.iter().enumerate() {
        let (w, h) = (64, 40);
        let s = floor_and_sphere(&format!("nasty_{i}"), light, w, h);
        let (f, _) = render(&s, w, h, None, RenderOptions::default());
        assert!(
            f.linear().iter().all(|c| c.is_finite()),
            "case {i}: non-finite pixel"
        );
    }
}

#[test]
fn bad_shadow_keys_are_one_line_errors() {
    let base = "[camera]\neye = [0.0, 1.0, 3.0]\ntarget = [0.0, 0.0, 0.0]\n";
    let cases = [
        ("[render]\nshadows = \"yes\"\n", "unknown value 'yes'"),
        (
            "[[light]]\ntype = \"directional\"\ndirection = [0.0, -1.0, 0.0]\nradius = 1.0\n",
            "`radius` does not apply",
        ),
        (
            "[[light]]\ntype = \"point\"\nposition = [0.0, 1.0, 0.0]\nangular_diameter = 1.0\n",
            "`angular_diameter` does not apply",
        ),
        (
            "[[light]]\ntype = \"point\"\nposition = [0.0, 1.0, 0.0]\nradius = -1.0\n",
            "must not be negative",
        ),
        (
            "[[light]]\ntype = \"directional\"\ndirection = [0.0, -1.0, 0.0]\nangular_diameter = 100.0\n",
            "at most 90",
        ),
    ];
    let dir = temp_dir("bad_shadow_keys");
    for (i, (extra, want)) in cases.iter().enumerate() {
        let p = dir.join(format!("s{i}.toml"));
        std::fs::write(&p, format!("{base}{extra}")).unwrap();
        let e = scene::load(p.to_str().unwrap())
            .err()
            .unwrap_or_else(|| panic!("case {i} loads"))
            .to_string();
        assert!(e.contains(want), "case {i}: {e}");
        assert!(!e.contains('\n'), "case {i}: one line: {e}");
    }
}

/// Shadows are on by default: a scene file without `[render] shadows`, and a model file
/// loaded on its own; a scene whose lights all have `cast_shadows = false` skips the pass.
#[test]
fn shadows_are_on_by_default() {
    let dir = temp_dir("shadows_default");
    let p = dir.join("s.toml");
    std::fs::write(
        &p,
        "[camera]\neye = [0.0, 2.0, 5.0]\ntarget = [0.0, 0.0, 0.0]\n\
         [[material]]\nname = \"m\"\n[[mesh]]\nsphere = { radius = 1.0 }\nmaterial = \"m\"\n\
         [[light]]\ntype = \"point\"\nposition = [0.0, 3.0, 0.0]\n",
    )
    .unwrap();
    let s = scene::load(p.to_str().unwrap()).expect("scene loads");
    assert!(s.shadows, "[render] shadows defaults to on");
    let (_, st) = render(&s, 32, 18, None, RenderOptions::default());
    assert_eq!(
        (st.shadows_skipped, st.shadow.maps),
        (0, 6),
        "a point light's cube"
    );
    let model = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/models/suzi.obj");
    assert!(scene::load(model.to_str().unwrap()).unwrap().shadows);
    std::fs::write(
        &p,
        "[camera]\neye = [0.0, 2.0, 5.0]\ntarget = [0.0, 0.0, 0.0]\n\
         [[material]]\nname = \"m\"\n[[mesh]]\nsphere = { radius = 1.0 }\nmaterial = \"m\"\n\
         [[light]]\ntype = \"point\"\nposition = [0.0, 3.0, 0.0]\ncast_shadows = false\n",
    )
    .unwrap();
    let s = scene::load(p.to_str().unwrap()).expect("scene loads");
    let (_, st) = render(&s, 32, 18, None, RenderOptions::default());
    assert_eq!(st.shadows_skipped, 1, "no light casts: skipped");
}

/// The path tracer samples a light with a size over its emitter: the penumbra of a straight
/// edge (a half-plane at height 1 over the floor, edge at x = −0.5) under a sun of angular
/// diameter 8° and under a sphere light of radius 0.2 matches the analytic visibility — the
/// fraction of the emitter's cone the edge leaves open, integrated here by quadrature over
/// the cone (no BVH, no integrator code). Both lights put the shadow's centre line at
/// x = 0.5, under the camera looking straight down.
#[test]
fn reference_penumbrae_match_the_emitters_cone() {
    use specula::internals::pathtrace::{ReferenceSettings, render_reference};
    let (w, h) = (64, 16);
    let lights = [
        "type = \"directional\"\ndirection = [1.0, -1.0, 0.0]\nangular_diameter = 8.0",
        "type = \"point\"\nposition = [-1.5, 2.0, 0.0]\nintensity = 4.0\nradius = 0.2",
    ];
    for (k, light) in lights.iter().enumerate() {
        let dir = temp_dir(&format!("pt_penumbra_{k}"));
        let p = dir.join("s.toml");
        std::fs::write(
            &p,
            format!(
                r#"
[camera]
eye = [0.5, 5.0, 0.0]
target = [0.5, 0.0, 0.0]
up = [0.0, 0.0, -1.0]
fov_y = 3.0
[image]
width = {w}
height = {h}
[environment]
color = [0.0, 0.0, 0.0]
lighting = false
background = false
[[material]]
name = "m"
base_color = [0.8, 0.8, 0.8]
roughness = 1.0
[[mesh]]
plane = {{ size = [20.0, 20.0] }}
material = "m"
[[mesh]]
plane = {{ size = [10.0, 10.0] }}
material = "m"
translate = [-5.5, 1.0, 0.0]
[[light]]
{light}
"#
            ),
        )
        .unwrap();
        let s = scene::load(p.to_str().unwrap()).expect("test scene loads");
        let (env, _) = specula::internals::env::load::load_environment(&s.environment).unwrap();
        let set = |visibility, spp| ReferenceSettings {
            visibility,
            pixel_centres: true,
            ..ReferenceSettings::for_scene(&s, spp)
        };
        let shadowed = render_reference(&s, &env, &set(true, 256), false).unwrap();
        let open = render_reference(&s, &env, &set(false, 1), false).unwrap();
        // The emitter's cone from a floor point: axis and cosine of its half-angle.
        let cone = |q: Vec3| -> (Vec3, f64) {
            match s.lights[0].kind {
                LightKind::Directional { direction } => (
                    -direction.normalize(),
                    (f64::from(s.lights[0].size) * 0.5).cos(),
                ),
                LightKind::Point { position, .. } | LightKind::Spot { position, .. } => {
                    let d = f64::from((position - q).length());
                    let sin = f64::from(s.lights[0].size) / d;
                    ((position - q).normalize(), (1.0 - sin * sin).sqrt())
                }
            }
        };
        // Fraction of the cone's directions (uniform in solid angle) that pass the edge.
        let analytic = |q: Vec3| -> f64 {
            let (axis, cos_max) = cone(q);
            let t = if axis.x.abs() < 0.9 { Vec3::X } else { Vec3::Y };
            let b1 = axis.cross(t).normalize();
            let b2 = axis.cross(b1);
            let n = 200;
            let mut open = 0usize;
            for i in 0..n {
                let c = 1.0 - (i as f64 + 0.5) / n as f64 * (1.0 - cos_max);
                let sn = (1.0 - c * c).sqrt();
                for j in 0..n {
                    let phi = std::f64::consts::TAU * (j as f64 + 0.5) / n as f64;
                    let d = b1 * (sn * phi.cos()) as f32
                        + b2 * (sn * phi.sin()) as f32
                        + axis * c as f32;
                    let x = q.x + d.x / d.y;
                    let z = q.z + d.z / d.y;
                    let blocked = d.y > 0.0 && (-10.5..-0.5).contains(&x) && z.abs() < 5.0;
                    open += !blocked as usize;
                }
            }
            open as f64 / (n * n) as f64
        };
        let (mut worst, mut penumbra) = (0.0f64, 0usize);
        for x in 0..w {
            let (mut sum, mut count) = (0.0f64, 0usize);
            for y in 0..h {
                let i = (y * w + x) as usize;
                let base = f64::from(open.radiance[i].max_element());
                assert!(
                    base > 1e-4,
                    "light {k}: pixel ({x}, {y}) is lit without shadows"
                );
                sum += f64::from(shadowed.radiance[i].max_element()) / base;
                count += 1;
            }
            let measured = sum / count as f64;
            let q = floor_point(&s, w, h, x, h / 2).expect("the camera sees the floor");
            let expected = analytic(q);
            worst = worst.max((measured - expected).abs());
            penumbra += (0.1..0.9).contains(&expected) as usize;
        }
        eprintln!(
            "light {k}: worst |measured − analytic| visibility over {w} columns {worst:.4}, {penumbra} penumbra columns"
        );
        // A point-sampled light would give a step (error up to 0.5 next to x = 0.5) and no
        // penumbra columns. Noise: 256 samples × 16 rows per column, σ ≤ 0.5/64 ≈ 0.008.
        assert!(penumbra >= 8, "light {k}: only {penumbra} penumbra columns");
        assert!(worst < 0.04, "light {k}: visibility off by {worst:.4}");
    }
}

/// `sample_emitter` draws directions inside the emitter's cone, uniformly in solid angle
/// (mean cosine to the axis (1 + cos_max)/2, as a uniform cone has), reaching the sphere's
/// near surface; its pdf is one over the cone's solid angle; inside the sphere nothing can
/// occlude (None).
#[test]
fn emitter_samples_fill_the_cone_uniformly() {
    use specula::internals::brdf::lights::incident;
    use specula::internals::pathtrace::integrator::{pdf_emitter, sample_emitter};
    let mut rng = Rng(7);
    let p = Vec3::new(0.3, 0.0, -0.2);
    let mut sphere = scene::Light::new(
        LightKind::Point {
            position: Vec3::new(1.0, 3.0, 0.5),
            range: 0.0,
        },
        Vec3::ONE,
    );
    sphere.size = 0.5;
    let mut sun = scene::Light::new(
        LightKind::Directional {
            direction: Vec3::new(0.2, -1.0, 0.1),
        },
        Vec3::ONE,
    );
    sun.size = 10f32.to_radians();
    for light in [sphere, sun] {
        let inc = incident(&light, p).expect("the light reaches p");
        let cos_max = match light.kind {
            LightKind::Directional { .. } => (f64::from(light.size) * 0.5).cos(),
            _ => {
                let s = f64::from(light.size) / f64::from(inc.distance);
                (1.0 - s * s).sqrt()
            }
        };
        let n = 20_000;
        let mut mean = 0.0f64;
        for _ in 0..n {
            let u = glam::Vec2::new(rng.f32(), rng.f32());
            let (l, dist) = sample_emitter(&light, &inc, u).expect("outside the sphere");
            let c = f64::from(l.dot(inc.l));
            assert!(
                c >= cos_max - 1e-5,
                "direction outside the cone: {c} < {cos_max}"
            );
            mean += c / n as f64;
            if let LightKind::Point { position, .. } = light.kind {
                // The ray's end lies on the sphere.
                let r = (p + l * dist - position).length();
                assert!((r - light.size).abs() < 1e-3, "end at radius {r}");
            } else {
                assert!(dist.is_infinite());
            }
        }
        let expected = (1.0 + cos_max) * 0.5;
        // σ of the mean of n uniform cosines ≤ (1 − cos_max)/√(12 n).
        assert!(
            (mean - expected).abs() < 4.0 * (1.0 - cos_max) / (12.0 * n as f64).sqrt() + 1e-7,
            "mean cosine {mean} vs {expected}"
        );
        let pdf = pdf_emitter(&light, inc.distance);
        let solid = std::f64::consts::TAU * (1.0 - cos_max);
        assert!(
            (pdf * solid - 1.0).abs() < 1e-6,
            "pdf {pdf} × solid angle {solid}"
        );
    }
    // A point inside the sphere is lit whatever lies around it.
    let inc = incident(&sphere, Vec3::new(1.0, 3.2, 0.5)).unwrap();
    assert!(sample_emitter(&sphere, &inc, glam::Vec2::splat(0.5)).is_none());
}

#[test]
fn hard_kernel_reach_bounds_every_rotated_tap() {
    // The window early-out and the coarse-block test assume no tap lands farther than
    // TAP_REACH × radius (HARD_REACH texels for a hard light) along u or v.
    use shadow::filter::{HARD_REACH, PCF_RADIUS, POISSON, ROTATIONS, TAP_REACH};
    let mut far = 0.0f32;
    for [px, py] in POISSON {
        for [c, s] in ROTATIONS {
            far = far
                .max((px * c - py * s).abs())
                .max((px * s + py * c).abs());
        }
        assert!((px * px + py * py).sqrt() <= TAP_REACH);
    }
    assert!(far * PCF_RADIUS <= HARD_REACH, "a tap reaches {far}");
    // floor(u − R) .. floor(u + R) spans at most WINDOW texels.
    assert!(2.0 * HARD_REACH < (shadow::map::WINDOW - 1) as f32);
}

#[test]
fn closed_outward_meshes_are_recognised() {
    use specula::internals::scene::primitives::{plane, uv_sphere};
    let sphere = uv_sphere(1.0, 32, 16);
    assert!(
        shadow::map::closed_outward(&sphere),
        "a UV sphere (seam copies) is closed"
    );
    assert!(
        !shadow::map::closed_outward(&plane(2.0, 2.0)),
        "a plane is open"
    );
    let mut holed = sphere.clone();
    holed.indices.remove(100);
    assert!(
        !shadow::map::closed_outward(&holed),
        "a missing triangle opens it"
    );
    let mut inside_out = sphere.clone();
    inside_out.flip_handedness();
    assert!(
        !shadow::map::closed_outward(&inside_out),
        "inside out faces inward"
    );
    // A mirror with the handedness fixed (what the loaders do) faces outward again.
    inside_out.transform = glam::Mat4::from_scale(Vec3::new(-1.0, 1.0, 1.0));
    assert!(
        shadow::map::closed_outward(&inside_out),
        "mirrored and flipped"
    );
}

#[test]
fn front_faces_of_closed_casters_give_the_same_maps() {
    // Culling a closed sphere's back faces (what prepare does when the light is outside
    // it) leaves its depth map as drawing both sides: every texel, sun, spot and cube.
    let lights = [
        "[[light]]\ntype = \"directional\"\ndirection = [-1.0, -1.0, 0.3]",
        "[[light]]\ntype = \"spot\"\nposition = [2.0, 5.0, 1.0]\ndirection = [-2.0, -5.0, -1.0]\nouter_angle = 50.0",
        "[[light]]\ntype = \"point\"\nposition = [-2.0, 3.5, 0.5]",
    ];
    for (k, light) in lights.iter().enumerate() {
        let (w, h) = (160, 100);
        let s = floor_and_sphere(&format!("front_only_{k}"), light, w, h);
        let sh = shadow::prepare(&s, w, h).expect("casts");
        assert!(
            sh.counters.back_faces_culled > 0,
            "light {k}: back faces culled"
        );
        let ls = sh.lights[0].as_ref().expect("the light has maps");
        let (mut differ, mut texels) = (0usize, 0usize);
        for m in &ls.maps {
            let both = shadow::map::render(
                &s.meshes,
                &[false, false],
                false,
                m.view_proj,
                m.projection,
                m.size,
                m.origin,
                m.axis,
                m.texel,
            );
            differ += m
                .depth
                .iter()
                .zip(&both.depth)
                .filter(|(a, b)| a != b)
                .count();
            texels += m.depth.len();
        }
        eprintln!("light {k}: {differ} of {texels} texels differ");
        // Measured: 0 (the snapped triangles share vertices: the rasterized surface is
        // closed, and the first face a texel's ray meets faces the light).
        assert_eq!(differ, 0, "light {k}: {differ} of {texels} texels differ");
    }
}

#[test]
fn million_triangle_casters_and_awkward_lights_have_no_acne() {
    // A 10⁶-triangle sphere, and lights at the camera, grazing and of zero radius: the
    // fraction of lit floor wrongly shadowed and of shadow wrongly lit, as in
    // no_acne_and_no_detached_shadows. Measured (640×400): 0 wrongly lit in every case;
    // wrongly shadowed 0 for the 45° sun, 0.0005 grazing, 0.0001 for the point light at
    // the camera, 0 for the zero-radius point (at 160×100 with the old 512-texel maps: 0
    // for all); the 1% bound is the same as there (acne bands darken tens of percent).
    let cases = [
        (
            "mtri_sun",
            (1024, 512),
            "[[light]]\ntype = \"directional\"\ndirection = [-1.0, -1.0, 0.3]\nintensity = 3.0",
        ),
        (
            "mtri_grazing",
            (1024, 512),
            "[[light]]\ntype = \"directional\"\ndirection = [-1.0, -0.12, -0.2]\nintensity = 3.0",
        ),
        (
            "mtri_point",
            (1024, 512),
            "[[light]]\ntype = \"point\"\nposition = [-2.0, 3.5, 0.5]\nintensity = 30.0\nradius = 0.0",
        ),
        (
            "at_camera",
            (64, 32),
            "[[light]]\ntype = \"point\"\nposition = [0.0, 4.0, 7.0]\nintensity = 60.0",
        ),
    ];
    for (name, sr, light) in cases {
        let (dark, lit, n) = acne_of(&format!("acne_{name}"), light, sr);
        eprintln!(
            "{name}: {dark:.4} of lit floor wrongly shadowed, {lit:.4} of shadow wrongly lit ({n} shadow px)"
        );
        if name != "at_camera" {
            assert!(n > 20, "{name}: the shadow is on screen ({n} px)");
        }
        assert!(dark <= 0.01, "{name}: acne {dark}");
        assert!(lit <= 0.01, "{name}: detached/missing shadow {lit}");
    }
}

#[test]
fn path_tracer_and_rasterizer_agree_on_a_mesh_that_does_not_cast() {
    // Floor, a casting sphere (left) and a non-casting one (right) under a sun: the
    // rasterizer's shadow maps and the path tracer's shadow rays must both shadow the
    // floor under the left sphere only. Compared per floor pixel: shadowed (< ½ of the
    // unshadowed value) in one and not the other.
    use specula::internals::pathtrace::{ReferenceSettings, render_reference};
    let (w, h) = (128, 64);
    let dir = temp_dir("pt_cast_shadows");
    let p = dir.join("s.toml");
    std::fs::write(
        &p,
        r#"
[camera]
eye = [0.0, 6.0, 4.0]
target = [0.0, 0.0, 0.0]
fov_y = 50.0
[image]
width = 128
height = 64
[environment]
color = [0.0, 0.0, 0.0]
lighting = false
background = false
[render]
shadows = "on"
[[material]]
name = "m"
base_color = [0.8, 0.8, 0.8]
roughness = 1.0
[[mesh]]
plane = { size = [20.0, 20.0] }
material = "m"
[[mesh]]
sphere = { radius = 0.8, segments = 48, rings = 24 }
material = "m"
translate = [-1.6, 1.2, 0.0]
[[mesh]]
sphere = { radius = 0.8, segments = 48, rings = 24 }
material = "m"
translate = [1.6, 1.2, 0.0]
cast_shadows = false
[[light]]
type = "directional"
direction = [0.2, -1.0, -0.3]
intensity = 3.0
"#,
    )
    .unwrap();
    let mut s = scene::load(p.to_str().unwrap()).expect("test scene loads");
    let (env, _) = specula::internals::env::load::load_environment(&s.environment).unwrap();
    let set = |visibility| ReferenceSettings {
        visibility,
        pixel_centres: true,
        ..ReferenceSettings::for_scene(&s, 1)
    };
    let pt_on = render_reference(&s, &env, &set(true), false).unwrap();
    let pt_off = render_reference(&s, &env, &set(false), false).unwrap();
    let (r_on, _) = render(&s, w, h, None, RenderOptions::default());
    s.shadows = false;
    let (r_off, _) = render(&s, w, h, None, RenderOptions::default());
    let (mut floor, mut disagree, mut pt_dark, mut dark_right) = (0usize, 0usize, 0usize, 0usize);
    for y in 0..h {
        for x in 0..w {
            if r_on.id(x, y) >= 2 {
                continue; // not the floor
            }
            let i = (y * w + x) as usize;
            let base = pt_off.radiance[i].max_element();
            if base < 1e-4 || r_off.pixel(x, y).max_element() < 1e-4 {
                continue;
            }
            floor += 1;
            let pt = pt_on.radiance[i].max_element() < 0.5 * base;
            let ra = r_on.pixel(x, y).max_element() < 0.5 * r_off.pixel(x, y).max_element();
            pt_dark += pt as usize;
            dark_right += (pt && x >= w / 2) as usize;
            disagree += (pt != ra) as usize;
        }
    }
    let frac = disagree as f64 / floor.max(1) as f64;
    eprintln!(
        "{floor} floor px, {pt_dark} shadowed in the reference ({dark_right} right half), {disagree} disagree ({frac:.4})"
    );
    assert!(
        pt_dark > 50,
        "the casting sphere's shadow is on screen ({pt_dark} px)"
    );
    assert_eq!(
        dark_right, 0,
        "the non-casting sphere shadows the reference"
    );
    // Measured: see the note; a 1.5-texel PCF edge flips a pixel ring, the non-casting
    // sphere's shadow (if the path tracer drew it) would be ~5% of the floor.
    assert!(frac <= 0.01, "{disagree} of {floor} floor pixels disagree");
}

#[test]
fn cube_faces_left_empty_are_never_picked() {
    // prepare draws a cube face with no casters when no visible receiver's box can pick
    // it (shadow::face_used). Every point of a box must pick a face the box "uses":
    // random boxes around random lights, points inside them and on their faces.
    let mut rng = Rng(0x5eed_cafe);
    let mut r = |a: f32, b: f32| a + (b - a) * rng.f32();
    let (mut tested, mut unused) = (0usize, 0usize);
    for _ in 0..2000 {
        let c = Vec3::new(r(-3.0, 3.0), r(-3.0, 3.0), r(-3.0, 3.0));
        let a = Vec3::new(r(-5.0, 5.0), r(-5.0, 5.0), r(-5.0, 5.0));
        let e = Vec3::new(r(0.0, 3.0), r(0.0, 0.5), r(0.0, 3.0));
        let (lo, hi) = (a - e, a + e);
        let used: Vec<bool> = (0..6).map(|f| shadow::face_used(f, c, lo, hi)).collect();
        unused += used.iter().filter(|u| !**u).count();
        for k in 0..64 {
            let mut p = Vec3::new(r(lo.x, hi.x), r(lo.y, hi.y), r(lo.z, hi.z));
            // Some points on the box's faces and corners (the extremes of the test).
            if k % 4 == 0 {
                p.x = if k % 8 == 0 { lo.x } else { hi.x };
            }
            if k % 3 == 0 {
                p.z = if k % 6 == 0 { lo.z } else { hi.z };
            }
            let f = shadow::cube_face(p - c);
            assert!(
                used[f],
                "box {lo}..{hi}, light {c}: point {p} picks face {f}"
            );
            tested += 1;
        }
    }
    eprintln!("{tested} points, {unused} of 12000 faces unused");
    // The test must exercise the skip: many boxes leave some face unused.
    assert!(unused > 1000, "only {unused} faces unused");
}

#[test]
fn a_caster_seen_by_one_cube_face_still_shadows() {
    // A point light 3 units over a 2×2 floor with a small sphere between: every receiver
    // point picks the −Y face (|dy| = 3 > |dx|, |dz| ≤ 1.6), so prepare draws that face
    // alone; the sphere's shadow must be there and the other faces empty.
    let dir = temp_dir("one_cube_face");
    let p = dir.join("s.toml");
    std::fs::write(
        &p,
        r#"
[camera]
eye = [0.0, 2.0, 4.0]
target = [0.0, 0.0, 0.0]
fov_y = 40.0
[image]
width = 160
height = 100
[render]
shadows = "on"
[[material]]
name = "m"
[[mesh]]
plane = { size = [2.0, 2.0] }
material = "m"
[[mesh]]
sphere = { radius = 0.3, segments = 32, rings = 16 }
material = "m"
translate = [0.0, 1.0, 0.0]
[[light]]
type = "point"
position = [0.0, 3.0, 0.0]
intensity = 10.0
"#,
    )
    .unwrap();
    let s = scene::load(p.to_str().unwrap()).expect("test scene loads");
    let sh = shadow::prepare(&s, 160, 100).expect("casts");
    let ls = sh.lights[0].as_ref().expect("the point light has a cube");
    assert_eq!(ls.maps.len(), 6);
    for (f, m) in ls.maps.iter().enumerate() {
        let drawn = m.depth.iter().filter(|&&d| d < shadow::map::EMPTY).count();
        if f == 3 {
            assert!(drawn > 0, "−Y face drew nothing");
        } else {
            assert_eq!(
                drawn, 0,
                "face {f} has {drawn} texels but no receiver picks it"
            );
        }
    }
    let up = Vec3::Y;
    let at = |x: f32, z: f32| {
        let q = Vec3::new(x, 0.0, z);
        let l = (Vec3::new(0.0, 3.0, 0.0) - q).normalize();
        sh.visibility(0, q, up, l, 0, 0)
    };
    assert_eq!(at(0.0, 0.0), 0.0, "under the sphere");
    assert_eq!(at(0.9, 0.9), 1.0, "the floor's corner");
    // And the same with the faces drawn by hand from every caster: same texels.
    for m in &ls.maps {
        let full = shadow::map::render(
            &s.meshes,
            &[false, false],
            false,
            m.view_proj,
            m.projection,
            m.size,
            m.origin,
            m.axis,
            m.texel,
        );
        if m.axis == Vec3::NEG_Y {
            assert!(m.depth == full.depth, "the drawn face differs");
        }
    }
}

#[test]
fn depth_only_pass_gives_the_colour_pass_depth() {
    // The shadow maps' depth-only path (transform_clip, FrontOptions::depth_only with the
    // plane_through_eye verdict, raster_tile_depth) against the colour pass's
    // (transform_mesh, the full front end, raster_tile): the same triangles set up and
    // the same depth bits in every tile, from the camera and from inside the scene (near-
    // plane clipping), culling on and off.
    use specula::internals::raster::bin::{FrontOptions, Grid, front_end};
    use specula::internals::raster::tile::TILE_PIXELS;
    use specula::internals::raster::transform::{transform_clip, transform_mesh};
    use specula::internals::raster::visibility::{
        TileBuffers, VisibilityOptions, raster_tile, raster_tile_depth,
    };
    let s = builtin("shadows", 200, 120);
    let (w, h) = (200, 120);
    let cam = s.camera.projection(w as f32 / h as f32) * s.camera.view();
    // A camera inside the red sphere's box, near the floor, looking across the scene:
    // triangles cross its near plane.
    let mut c = s.camera.clone();
    c.eye = Vec3::new(-1.2, 0.5, 0.3);
    c.target = Vec3::new(1.0, 0.5, -0.6);
    let inside = c.projection(1.0) * c.view();
    let mut drawn = 0usize;
    for (v, vp) in [cam, inside].into_iter().enumerate() {
        for cull in [true, false] {
            let full: Vec<_> = s
                .meshes
                .iter()
                .map(|m| Some(transform_mesh(m, vp)))
                .collect();
            let clip: Vec<_> = s
                .meshes
                .iter()
                .map(|m| Some(transform_clip(m, vp)))
                .collect();
            for (a, b) in full.iter().zip(&clip) {
                let (a, b) = (a.as_ref().unwrap(), b.as_ref().unwrap());
                assert!(a.clip == b.clip, "clip positions differ");
            }
            let grid = Grid::new(w, h);
            let opts = |depth_only| FrontOptions {
                cull_backfaces: cull,
                depth_only,
                ..FrontOptions::default()
            };
            let bf = front_end(&s.meshes, &full, grid, opts(false));
            let bd = front_end(&s.meshes, &clip, grid, opts(true));
            assert_eq!(bf.stats.raster_tris, bd.stats.raster_tris, "view {v}");
            assert_eq!(bf.stats.culled_zero_area, bd.stats.culled_zero_area);
            assert_eq!(bf.stats.bin_entries, bd.stats.bin_entries);
            for ti in 0..grid.tiles() {
                let mut ids = vec![u32::MAX; TILE_PIXELS];
                let mut z = [0.0f32; TILE_PIXELS];
                let mut rc = Default::default();
                let mut buf = TileBuffers {
                    ids: &mut ids,
                    depth: &mut z,
                    overdraw: &mut [],
                };
                let o = VisibilityOptions {
                    hiz: true,
                    count_overdraw: false,
                };
                let a = raster_tile(ti, &bf, o, |_, _, _| 0xFF, &mut buf, &mut rc);
                let mut zd = [0.0f32; TILE_PIXELS];
                let b = raster_tile_depth(ti, &bd, true, &mut zd, &mut rc);
                assert_eq!(a, b, "view {v} tile {ti}: emptiness");
                let bits = |z: &[f32]| z.iter().map(|d| d.to_bits()).collect::<Vec<_>>();
                assert!(bits(&z) == bits(&zd), "view {v} tile {ti}: depth differs");
                drawn += z.iter().filter(|&&d| d > 0.0).count();
            }
        }
    }
    assert!(drawn > 10_000, "only {drawn} pixels drawn");
}

#[test]
fn plane_through_eye_is_when_the_barycentric_matrix_fails() {
    use glam::Vec4;
    use specula::internals::raster::setup::{barycentric_matrix, plane_through_eye};
    let mut rng = Rng(0xdead_beef);
    let mut degenerate = 0;
    for k in 0..20_000 {
        let mut r = |a: f32, b: f32| a + (b - a) * rng.f32();
        let c: [Vec4; 3] = if k % 2 == 0 {
            // (x, y, w) on a plane through the eye: small integer combinations of two
            // integer vectors, exactly dependent in f32.
            let u = Vec4::new(
                r(-4.0, 4.0).round(),
                r(-4.0, 4.0).round(),
                0.0,
                r(1.0, 4.0).round(),
            );
            let v = Vec4::new(
                r(-4.0, 4.0).round(),
                r(-4.0, 4.0).round(),
                0.0,
                r(1.0, 4.0).round(),
            );
            std::array::from_fn(|_| {
                let (a, b) = (r(-3.0, 3.0).round(), r(-3.0, 3.0).round());
                let mut p = u * a + v * b;
                p.z = r(0.0, 1.0);
                p
            })
        } else {
            let s = if k % 4 == 1 { 1e-20 } else { 3.0 };
            std::array::from_fn(|_| Vec4::new(r(-s, s), r(-s, s), r(0.0, 1.0), r(1e-3, 5.0)))
        };
        let none = barycentric_matrix(c, 640, 360).is_none();
        degenerate += none as usize;
        assert_eq!(plane_through_eye(c), none, "{c:?}");
    }
    assert!(degenerate > 1000, "only {degenerate} degenerate triangles");
}

#[test]
fn map_sizes_follow_the_image_size() {
    // The maps' texels follow the screen pixel's footprint (shadow::Density): half the
    // image height, twice the texel (so about half the side), until MIN_MAP / the caps.
    let sizes = |w: u32, h: u32| -> Vec<(u32, f32)> {
        let s = builtin("shadows", w, h);
        let sh = shadow::prepare(&s, w, h).expect("the scene casts");
        sh.lights
            .iter()
            .flatten()
            .map(|l| (l.maps[0].size, l.maps[0].texel))
            .collect()
    };
    let big = sizes(1920, 1080);
    let half = sizes(960, 540);
    let small = sizes(160, 90);
    eprintln!("1080p {big:?}\n540p {half:?}\n90p {small:?}");
    assert_eq!(big.len(), 3);
    for ((a, ta), (b, tb)) in big.iter().zip(&half) {
        // Whole tiles (64) and the directional map's 64-texel pad round the halving.
        let capped = *a == shadow::MAX_MAP || *a == shadow::MAX_FACE;
        assert!(
            capped || a.abs_diff(2 * b) <= 2 * 64 + 64,
            "1080p {a} vs 540p {b}"
        );
        let r = tb / ta;
        assert!(capped || (1.6..=2.4).contains(&r), "texel ratio {r}");
        assert!(*a <= shadow::MAX_MAP && *b >= shadow::MIN_MAP);
    }
    for (a, _) in &small {
        assert!(
            *a <= shadow::MIN_MAP + 2 * shadow::FIT_PAD,
            "160×90 map of {a}"
        );
    }
}

#[test]
fn first_ring_equals_the_full_kernel_where_the_taps_agree() {
    // The PCF filter reads filter::RING taps first and stops when they all agree. Against
    // the full 16-tap kernel (filter::visibility_full_kernel): identical wherever the full
    // kernel is 0 or 1, never off by more than 8/16 elsewhere, and the 8-lane lookup
    // follows the scalar one (lookup_lanes_match_the_scalar_twin).
    for (name, (lo, hi)) in [
        (
            "shadows",
            (Vec3::new(-3.0, 0.0, -3.0), Vec3::new(3.0, 1.5, 3.0)),
        ),
        (
            "spheres",
            (Vec3::new(-7.0, -5.5, -0.8), Vec3::new(7.0, 5.5, 0.8)),
        ),
    ] {
        let (w, h) = (320, 180);
        let s = builtin(name, w, h);
        let sh = shadow::prepare(&s, w, h).expect("the scene casts");
        let mut rng = Rng(11);
        let (mut total, mut partial, mut differ) = (0usize, 0usize, 0usize);
        for _ in 0..20000 {
            let p = Vec3::new(
                rng.range(lo.x, hi.x),
                rng.range(lo.y, hi.y),
                rng.range(lo.z, hi.z),
            );
            let n = Vec3::new(rng.range(-0.3, 0.3), 1.0, rng.range(-0.3, 0.3)).normalize();
            let (x, y) = ((rng.f32() * 320.0) as u32, (rng.f32() * 180.0) as u32);
            for (li, light) in s.lights.iter().enumerate() {
                let Some(ls) = &sh.lights[li] else { continue };
                let l = match light.kind {
                    LightKind::Directional { direction } => -direction.normalize(),
                    LightKind::Point { position, .. } | LightKind::Spot { position, .. } => {
                        (position - p).normalize()
                    }
                };
                let f = ls.cube_at.map_or(0, |c| shadow::cube_face(p - c));
                let m = &ls.maps[f];
                let full = shadow::filter::visibility_full_kernel(m, ls.soft, p, n, l, x, y);
                let ring = shadow::filter::visibility(m, ls.soft, p, n, l, x, y);
                total += 1;
                if full == 0.0 || full == 1.0 {
                    assert_eq!(ring, full, "{name}: light {li} at {p}");
                } else {
                    partial += 1;
                    differ += (ring != full) as usize;
                    assert!((ring - full).abs() <= 0.5, "{name}: {ring} vs {full}");
                }
            }
        }
        eprintln!("{name}: {partial} of {total} lookups partial, {differ} changed by the ring");
        assert!(
            partial > 50,
            "{name}: the test reaches penumbrae ({partial})"
        );
    }
}

#[test]
fn span_early_out_equals_the_full_filter_on_penumbrae() {
    // The soft lights' per-span test (min/max pyramid, filter::span_early_out) decides a
    // span's lanes lit or shadowed only when every tap's outcome is known, so the 8-lane
    // lookup with it must equal the lookup without it bit for bit (bound 0). Spans of 8
    // adjacent pixels where the camera ray meets the floor of `shadows` (three soft lights:
    // sun, spot, point; the floor under the three casters holds umbrae and penumbrae), and
    // of 8 points along a random segment (casters' surfaces and insides).
    let (w, h) = (320, 180);
    let s = builtin("shadows", w, h);
    let sh = shadow::prepare(&s, w, h).expect("the scene casts");
    let ls = light_dir;
    let (mut lanes, mut zero, mut one, mut partial) = (0usize, 0usize, 0usize, 0usize);
    let mut check = |pts: [Vec3; 8], n: Vec3, x: u32, y: u32| {
        for (li, light) in s.lights.iter().enumerate() {
            let l = V3x8::from_lanes(std::array::from_fn(|i| ls(&light.kind, pts[i])));
            let (p, n8) = (V3x8::from_lanes(pts), V3x8::splat(n));
            let fast = sh.visibility8_with(li, p, n8, l, x, y, true).to_array();
            let full = sh.visibility8_with(li, p, n8, l, x, y, false).to_array();
            for i in 0..8 {
                assert_eq!(
                    fast[i].to_bits(),
                    full[i].to_bits(),
                    "light {li}, lane {i} at {}: {} with the span test, {} without",
                    pts[i],
                    fast[i],
                    full[i]
                );
                lanes += 1;
                match full[i] {
                    0.0 => zero += 1,
                    1.0 => one += 1,
                    _ => partial += 1,
                }
            }
        }
    };
    for y in 0..h {
        for x in (0..w).step_by(8) {
            let pts: Vec<Vec3> = (0..8)
                .filter_map(|i| floor_point(&s, w, h, x + i, y))
                .collect();
            if let Ok(pts) = <[Vec3; 8]>::try_from(pts) {
                check(pts, Vec3::Y, x, y);
            }
        }
    }
    let mut rng = Rng(5);
    for _ in 0..4000 {
        let a = Vec3::new(
            rng.range(-2.0, 2.0),
            rng.range(0.0, 1.3),
            rng.range(-1.5, 1.5),
        );
        let d = Vec3::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        ) * 0.01;
        let n = Vec3::new(rng.range(-1.0, 1.0), 1.0, rng.range(-1.0, 1.0)).normalize();
        let (x, y) = ((rng.f32() * 300.0) as u32 & !7, (rng.f32() * 180.0) as u32);
        check(std::array::from_fn(|i| a + d * i as f32), n, x, y);
    }
    eprintln!("{lanes} lanes: {zero} shadowed, {one} lit, {partial} in penumbrae");
    // The test reaches all three cases (measured: see docs/shadows.md, "Measured").
    assert!(partial > 1000 && zero > 1000 && one > 1000);
}

#[test]
fn box_lit_boxes_give_only_lit_lookups() {
    // The shader skips a light's lookups for a tile (or band of rows) whose visible points'
    // box `Shadows::box_lit` calls free of blockers: every lookup at a point of such a box,
    // with any normal and at any pixel, must then return exactly 1. Random boxes over the
    // floor and casters of `shadows` (three soft lights, their sizes raised so the blocker
    // search reaches far past the pyramid blocks' slack: with the search reach dropped
    // from box_lit, this test fails), 64 points per box and light: the corners and random
    // interior points, random normals.
    let (w, h) = (320, 180);
    let mut s = builtin("shadows", w, h);
    for l in &mut s.lights {
        l.size *= 10.0;
    }
    let sh = shadow::prepare(&s, w, h).expect("the scene casts");
    let ls = light_dir;
    let mut rng = Rng(11);
    let (mut lit, mut unsure) = (0usize, 0usize);
    for _ in 0..3000 {
        let c = Vec3::new(
            rng.range(-3.0, 3.0),
            rng.range(0.0, 1.4),
            rng.range(-2.5, 2.5),
        );
        let e = Vec3::new(rng.f32(), rng.f32() * 0.3, rng.f32()) * rng.range(0.01, 0.6);
        let (lo, hi) = (c - e, c + e);
        for (li, light) in s.lights.iter().enumerate() {
            if !sh.box_lit(li, lo, hi) {
                unsure += 1;
                continue;
            }
            lit += 1;
            for k in 0..8 {
                let pts: [Vec3; 8] = std::array::from_fn(|i| {
                    let t = if k == 0 {
                        // The corners first.
                        Vec3::new((i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32)
                    } else {
                        Vec3::new(rng.f32(), rng.f32(), rng.f32())
                    };
                    lo + (hi - lo) * t
                });
                let n = Vec3::new(
                    rng.range(-1.0, 1.0),
                    rng.range(-0.2, 1.0),
                    rng.range(-1.0, 1.0),
                )
                .normalize_or(Vec3::Y);
                let l = V3x8::from_lanes(std::array::from_fn(|i| ls(&light.kind, pts[i])));
                let (x, y) = ((rng.f32() * 300.0) as u32 & !7, (rng.f32() * 180.0) as u32);
                let v = sh
                    .visibility8(li, V3x8::from_lanes(pts), V3x8::splat(n), l, x, y)
                    .to_array();
                for i in 0..8 {
                    assert_eq!(
                        v[i], 1.0,
                        "light {li}, box {lo}..{hi} called lit, but {} sees {}",
                        pts[i], v[i]
                    );
                }
            }
        }
    }
    eprintln!("box_lit: {lit} boxes lit, {unsure} not decided");
    // Both outcomes are reached, so the check above has boxes to check.
    assert!(lit > 500 && unsure > 500, "{lit} lit, {unsure} not decided");
}

/// The unit direction from `p` towards a light.
fn light_dir(light: &LightKind, p: Vec3) -> Vec3 {
    match *light {
        LightKind::Directional { direction } => -direction.normalize(),
        LightKind::Point { position, .. } | LightKind::Spot { position, .. } => {
            (position - p).normalize()
        }
    }
}
