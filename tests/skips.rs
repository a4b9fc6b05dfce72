//! Every work-skipping optimisation changes no pixel, and its counter proves it happens
//! on a scene built so the expected count is known.

use crate::common::builtin;
use glam::{Mat4, Vec3};
use specula::internals::env::ibl::{Ibl, IblSettings};
use specula::internals::render::{self, RenderOptions, Stats};
use specula::internals::scene::{Scene, primitives};
use specula::internals::shade::ImageLight;

fn run(s: &Scene, ibl: Option<&Ibl>, opts: RenderOptions) -> (Vec<u32>, Vec<u32>, Stats) {
    let (w, h) = (s.image.width, s.image.height);
    let (f, st) = render::render(s, w, h, ibl.map(|i| i as &dyn ImageLight), opts);
    let bits = f
        .linear()
        .iter()
        .flat_map(|c| c.to_array().map(f32::to_bits))
        .collect();
    (bits, f.id_rows(), st)
}

#[test]
fn all_skips_on_equal_all_skips_off_bit_for_bit() {
    for name in [
        "spheres",
        "suzanne",
        "bunny",
        "lights",
        "many_lights",
        "textured",
    ] {
        let s = builtin(name, 192, 108);
        let ibl = specula::internals::env::needs_preparing(&s.environment).then(|| {
            Ibl::uncached(
                &s.environment,
                &IblSettings {
                    face_size: 32,
                    prefilter_samples: 64,
                    ..Default::default()
                },
            )
            .unwrap()
        });
        let (a, ida, _) = run(&s, ibl.as_ref(), RenderOptions::ALL_SKIPS);
        let (b, idb, _) = run(&s, ibl.as_ref(), RenderOptions::NO_SKIPS);
        assert_eq!(ida, idb, "{name}: visibility differs");
        assert!(a == b, "{name}: pixels differ with skips on and off");
    }
}

#[test]
fn mesh_outside_the_frustum_is_never_transformed() {
    let mut s = builtin("lights", 64, 36);
    let mut behind = primitives::uv_sphere(1.0, 16, 8);
    behind.transform =
        Mat4::from_translation(s.camera.eye + (s.camera.eye - s.camera.target) * 3.0);
    s.meshes.push(behind);
    let (_, _, st) = run(&s, None, RenderOptions::ALL_SKIPS);
    assert_eq!(st.front.meshes_culled, 1);
    let (_, _, st) = run(&s, None, RenderOptions::NO_SKIPS);
    assert_eq!(st.front.meshes_culled, 0);
}

#[test]
fn back_faces_of_a_closed_sphere_are_culled_before_setup() {
    let mut s = builtin("lights", 96, 54);
    s.meshes.truncate(1); // the steel sphere alone
    let n = s.meshes[0].indices.len() as u64;
    let (_, _, st) = run(&s, None, RenderOptions::ALL_SKIPS);
    // Seen from outside, about half of a closed sphere faces away.
    assert!(
        (n * 4 / 10..n * 6 / 10).contains(&st.front.culled_backface),
        "{} of {n}",
        st.front.culled_backface
    );
}

#[test]
fn hierarchical_depth_rejects_a_hidden_wall() {
    // Two screen-filling walls, the near one first in submission order: every block of the
    // far one is behind it.
    let mut s = builtin("lights", 128, 64);
    let wall = |z: f32| {
        let mut m = primitives::plane(100.0, 100.0);
        m.transform = Mat4::from_translation(Vec3::new(0.0, 0.0, z))
            * Mat4::from_rotation_x(std::f32::consts::FRAC_PI_2);
        m
    };
    s.camera.eye = Vec3::new(0.0, 0.0, 5.0);
    s.camera.target = Vec3::ZERO;
    s.meshes = vec![wall(0.0), wall(-1.0)];
    let (_, _, st) = run(&s, None, RenderOptions::ALL_SKIPS);
    let blocks = (128 / 8) * (64 / 8);
    // Blocks on the near wall's diagonal are covered by two triangles, each partly, so
    // their bound is not raised (measured: 120 of 128 rejected).
    assert!(
        st.raster.blocks_hiz_rejected >= blocks - 16,
        "{:?}",
        st.raster
    );
    // The first wall's blocks are all fully covered: no edge test ran inside them
    // (two triangles per wall; the diagonal crosses some blocks).
    assert!(st.raster.blocks_full >= blocks - 2 * 16, "{:?}", st.raster);
    let (_, _, st) = run(&s, None, RenderOptions::NO_SKIPS);
    assert_eq!(st.raster.blocks_hiz_rejected, 0);
}

#[test]
fn tiled_light_culling_evaluates_only_nearby_lights() {
    let s = builtin("many_lights", 320, 180);
    let (_, _, on) = run(&s, None, RenderOptions::ALL_SKIPS);
    let (_, _, off) = run(&s, None, RenderOptions::NO_SKIPS);
    assert!(
        off.lights_per_pixel() >= 1024.0,
        "{}",
        off.lights_per_pixel()
    );
    // Range-0.9 lights at 4 per unit²: a point is reached by ~10, a 64×64 tile's box (which
    // spans a long stretch of floor at 320×180) by more. Measured 161 of 1024 here (55 at
    // 960×540); 250 would mean the culling stopped working.
    assert!(on.lights_per_pixel() < 250.0, "{}", on.lights_per_pixel());
}

#[test]
fn shader_variant_matches_what_the_scene_needs_and_black_background_is_not_written() {
    let lights = builtin("lights", 64, 36);
    let (_, _, st) = run(&lights, None, RenderOptions::ALL_SKIPS);
    assert_eq!(st.variant.map(|v| v.name()), Some("lights"));
    assert!(st.background_spans_skipped > 0);
    let (_, _, st) = run(&lights, None, RenderOptions::NO_SKIPS);
    assert_eq!(st.variant.map(|v| v.name()), Some("lights+ibl"));
    assert_eq!(st.background_spans_skipped, 0);
    let furnace = builtin("furnace", 64, 32);
    let ibl = Ibl::uncached(&furnace.environment, &IblSettings::default()).unwrap();
    let (_, _, st) = run(&furnace, Some(&ibl), RenderOptions::ALL_SKIPS);
    assert_eq!(st.variant.map(|v| v.name()), Some("ibl"));
    assert_eq!(st.light_evals, 0);
}
