//! The rasterizer against the path-traced reference on the same scenes: with punctual
//! lights only both evaluate the same closed form, so interior pixels must agree to f32
//! rounding; with image light the split-sum approximations show, and the error is
//! measured and bounded.

use crate::common::builtin;
use glam::Vec3;
use specula::internals::env::ibl::{Ibl, IblSettings};
use specula::internals::pathtrace::{ReferenceSettings, render_reference};
use specula::internals::render::{self, RenderOptions};
use specula::internals::scene::{Geometry, NO_TRIANGLE};
use specula::internals::shade::ImageLight;

#[test]
fn punctual_lights_agree_with_the_reference_to_1e_3_inside_triangles() {
    // Each geometry term: the rasterizer and the tracer use the scene's, so what remains
    // is the same closed form evaluated twice.
    for g in Geometry::ALL {
        punctual_agreement(g);
    }
}

fn punctual_agreement(g: Geometry) {
    let (w, h) = (160, 90);
    let mut s = builtin("lights", w, h);
    s.geometry = g;
    // The reference below has visibility off: the rasterizer without shadows.
    s.shadows = false;
    let (frame, _) = render::render(&s, w, h, None, RenderOptions::default());
    let (env, _) = specula::internals::env::load::load_environment(&s.environment).unwrap();
    let set = ReferenceSettings {
        visibility: false,
        pixel_centres: true,
        ..ReferenceSettings::for_scene(&s, 1)
    };
    let reference = render_reference(&s, &env, &set, false).unwrap();
    let ids = frame.id_rows();
    let raster = frame.linear();
    let (mut compared, mut worst) = (0, 0.0f32);
    let peak = reference
        .radiance
        .iter()
        .map(|c| c.max_element())
        .fold(0.0, f32::max);
    for y in 1..h as usize - 1 {
        for x in 1..w as usize - 1 {
            let id = ids[y * w as usize + x];
            // Interior: the 3×3 neighbourhood shows the same triangle, so both renderers hit
            // it at this pixel centre whatever their edge rules.
            let interior = id != NO_TRIANGLE
                && (0..9).all(|k| ids[(y + k / 3 - 1) * w as usize + x + k % 3 - 1] == id);
            if !interior {
                continue;
            }
            let (a, b) = (
                raster[y * w as usize + x],
                reference.radiance[y * w as usize + x],
            );
            let e = ((a - b).abs() / b.max(Vec3::splat(1e-3 * peak))).max_element();
            worst = worst.max(e);
            compared += 1;
        }
    }
    assert!(compared > 5000, "only {compared} interior pixels");
    // Same BRDF, lights and geometry in f32 on both sides; what differs is the position
    // (from depth vs from the ray hit) and the barycentrics (matrix vs ray/triangle): the
    // issue's bound of 1e-3 holds with room (measured worst in the test's output).
    println!(
        "punctual agreement, {}: {compared} interior pixels, worst relative error {worst:.2e}",
        g.name()
    );
    assert!(worst < 1e-3, "{g:?}: worst relative error {worst}");
}

#[test]
fn image_light_error_on_spheres_is_bounded() {
    image_light_error_on_spheres(Geometry::SchlickGgx);
}

/// The same comparison with each exact term on both sides: the split sum (its DFG table
/// built for the term) against the reference with the term, within the same bounds.
#[test]
fn image_light_error_on_spheres_is_bounded_for_the_exact_terms() {
    image_light_error_on_spheres(Geometry::Smith);
    image_light_error_on_spheres(Geometry::SmithCorrelated);
}

fn image_light_error_on_spheres(g: Geometry) {
    let (w, h) = (96, 54);
    let mut s = builtin("spheres", w, h);
    s.geometry = g;
    // The reference below has visibility off: the rasterizer without shadows.
    s.shadows = false;
    let settings = IblSettings::for_geometry(g);
    let ibl = Ibl::uncached(&s.environment, &settings).unwrap();
    let (frame, _) = render::render(
        &s,
        w,
        h,
        Some(&ibl as &dyn ImageLight),
        RenderOptions::default(),
    );
    let set = ReferenceSettings {
        visibility: false,
        ..ReferenceSettings::for_scene(&s, 64)
    };
    let reference = render_reference(&s, ibl.env_map(), &set, false).unwrap();
    let (m, _) =
        specula::internals::compare::compare(&reference.radiance, &frame.linear(), w, h).unwrap();
    println!(
        "spheres, {}, default IBL vs 64 spp reference (visibility off): {}",
        g.name(),
        m.report()
    );
    // Measured here (96×54, default IBL: 128² cube, irradiance cube, dominant direction, no
    // multiscatter): FLIP mean 0.171, relMSE 0.117 (0.172 and 0.145 with SH9 and the plain
    // mirror direction). That sum holds three things: edge aliasing (the reference integrates the
    // pixel area, the rasterizer samples one point; at 96×54 silhouettes are a large part
    // of the image), the split-sum and SH9 approximations (worst at grazing angles on
    // rough spheres), and the reference's own noise at 64 spp (mean relative standard
    // error 0.03). The bounds leave ~25% headroom; with multiscatter on, FLIP is 0.178 and
    // relMSE 0.225 (rough metals 3× too bright), which the relMSE bound rejects.
    assert!(m.flip_mean < 0.21, "{g:?}: FLIP mean {}", m.flip_mean);
    assert!(m.relmse < 0.18, "{g:?}: relMSE {}", m.relmse);
}
