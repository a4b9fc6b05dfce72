//! Whole frames: determinism across thread counts, finiteness, and the visibility buffer.

use crate::common::builtin;
use specula::internals::render::{self, Frame, RenderOptions};
use specula::internals::scene::Scene;

fn render_with_threads(scene: &Scene, threads: usize) -> Frame {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("pool");
    pool.install(|| {
        render::render(
            scene,
            scene.image.width,
            scene.image.height,
            None,
            RenderOptions::default(),
        )
        .0
    })
}

#[test]
fn image_is_bit_identical_with_one_and_two_threads() {
    for name in ["spheres", "lights", "suzanne"] {
        let s = builtin(name, 200, 120);
        let a = render_with_threads(&s, 1);
        let b = render_with_threads(&s, 2);
        assert_eq!(a.ids, b.ids, "{name}: visibility differs");
        let bits = |f: &Frame| {
            f.color
                .iter()
                .flat_map(|c| c.to_array().map(f32::to_bits))
                .collect::<Vec<_>>()
        };
        assert!(
            bits(&a) == bits(&b),
            "{name}: colours differ between 1 and 2 threads"
        );
    }
}

#[test]
fn every_builtin_renders_finite_non_negative_pixels() {
    for b in specula::internals::scene::builtin::ALL {
        let s = builtin(b.name, 96, 54);
        let (f, stats) = render::render(&s, 96, 54, None, RenderOptions::default());
        assert!(
            f.linear()
                .iter()
                .all(|c| c.is_finite() && c.min_element() >= 0.0),
            "{}",
            b.name
        );
        assert!(stats.visible_pixels > 0, "{}: nothing visible", b.name);
    }
}

#[test]
fn each_pixel_is_shaded_once() {
    // The sphere grid overlaps nothing, suzanne overlaps itself heavily: either way the
    // shader runs once per visible pixel plus the helper lanes of partially covered spans.
    for name in ["spheres", "suzanne"] {
        let s = builtin(name, 320, 180);
        let (f, stats) = render::render(&s, 320, 180, None, RenderOptions::default());
        let visible = f
            .id_rows()
            .iter()
            .filter(|&&i| i != specula::internals::scene::NO_TRIANGLE)
            .count() as u64;
        assert_eq!(stats.visible_pixels, visible);
        let lanes_per_pixel = stats.shaded_lanes as f64 / visible as f64;
        assert!(
            (1.0..1.5).contains(&lanes_per_pixel),
            "{name}: {lanes_per_pixel} lanes per pixel"
        );
    }
}

#[test]
fn culling_changes_no_pixel() {
    let s = builtin("suzanne", 160, 90);
    let on = render::render(&s, 160, 90, None, RenderOptions::default()).0;
    let off = render::render(
        &s,
        160,
        90,
        None,
        RenderOptions {
            cull_backfaces: false,
            cull_meshes: false,
            ..Default::default()
        },
    )
    .0;
    assert_eq!(on.ids, off.ids);
    assert_eq!(on.color, off.color);
}

#[test]
fn debug_views_show_what_they_name() {
    use specula::internals::shade::DebugView;
    let s = builtin("furnace", 96, 48);
    let opts = |debug| RenderOptions {
        debug,
        ..Default::default()
    };
    // Normals: the pixel nearest the left sphere's centre faces the camera (+Z).
    let (f, _) = render::render(&s, 96, 48, None, opts(DebugView::Normals));
    let c = f.pixel(28, 24);
    assert!(
        (c - glam::Vec3::new(0.5, 0.5, 1.0)).length() < 0.1,
        "normal colour {c:?}"
    );
    // Metallic: the left sphere is dielectric (0), the right metal (1); background 0.
    let (f, _) = render::render(&s, 96, 48, None, opts(DebugView::Metallic));
    assert_eq!(f.pixel(28, 24).x, 0.0);
    assert_eq!(f.pixel(68, 24).x, 1.0);
    // Overdraw without back-face culling: a closed sphere is hit twice inside its outline.
    let (f, _) = render::render(
        &s,
        96,
        48,
        None,
        RenderOptions {
            debug: DebugView::Overdraw,
            cull_backfaces: false,
            ..Default::default()
        },
    );
    assert_eq!(f.pixel(28, 24), DebugView::overdraw_colour(2));
    assert_eq!(f.pixel(1, 1), DebugView::overdraw_colour(0));
    // Tiles: the grid line at x = 64.
    let (f, _) = render::render(&s, 96, 48, None, opts(DebugView::Tiles));
    assert_eq!(f.pixel(64, 10), glam::Vec3::new(1.0, 0.0, 1.0));
}

#[test]
fn white_furnace_renders_one() {
    use specula::internals::env::ibl::{Ibl, IblSettings};
    // Uniform environment of radiance 1, no other light: the white Lambert sphere
    // (reflectance 0, so no specular lobe at all) must render exactly 1, and the F0 = 1
    // metal with multiscatter compensation 1 within 1%.
    let s = builtin("furnace", 120, 60);
    let settings = IblSettings {
        multiscatter: true,
        ..IblSettings::default()
    };
    let ibl = Ibl::uncached(&s.environment, &settings).unwrap();
    let (f, _) = render::render(&s, 120, 60, Some(&ibl), RenderOptions::default());
    let ids = f.id_rows();
    let first_metal = s.meshes[0].indices.len() as u32;
    let (mut lambert, mut metal) = (0, 0);
    for y in 0..60 {
        for x in 0..120 {
            let id = ids[y * 120 + x];
            if id == specula::internals::scene::NO_TRIANGLE {
                continue;
            }
            let c = f.pixel(x as u32, y as u32);
            if id < first_metal {
                assert!(
                    (c - glam::Vec3::ONE).abs().max_element() < 1e-3,
                    "Lambert pixel ({x},{y}) = {c:?}"
                );
                lambert += 1;
            } else {
                assert!(
                    (c - glam::Vec3::ONE).abs().max_element() < 1e-2,
                    "metal pixel ({x},{y}) = {c:?}"
                );
                metal += 1;
            }
        }
    }
    assert!(lambert > 500 && metal > 500, "{lambert} {metal}");
}
