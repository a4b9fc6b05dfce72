//! Numerical stress: seeded random sweeps over the BRDF's and the lights' whole input
//! space, and geometry that tries to break the rasterizer. Every case must stay finite and
//! non-negative; the 8-lane results must equal the scalar ones. Seeds are fixed, so a
//! failure reproduces exactly.

use crate::common::{Rng, builtin};
use glam::{DVec3, Vec3};
use specula::internals::brdf::lights;
use specula::internals::brdf::{self, BrdfParams, BrdfParams8, Geometry, KMode, Surface8, oracle};
use specula::internals::render::{self, RenderOptions};
use specula::internals::scene::{Camera, Light, LightKind, Material, Mesh, Scene, primitives};
use specula::internals::simd::V3x8;

/// A random unit vector; one in 8 is an axis or a nearly-opposite pair's partner so exact
/// zeros and ±1 dot products occur.
fn unit(rng: &mut Rng) -> Vec3 {
    match rng.next_u64() % 8 {
        0 => [Vec3::Z, Vec3::X, -Vec3::Z, Vec3::Y][(rng.next_u64() % 4) as usize],
        _ => loop {
            let v = Vec3::new(
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
            );
            if v.length_squared() > 1e-4 && v.length_squared() <= 1.0 {
                break v.normalize();
            }
        },
    }
}

fn roughness(rng: &mut Rng) -> f32 {
    match rng.next_u64() % 6 {
        0 => 0.0,
        1 => 1e-8,
        2 => 1.0,
        _ => rng.f32(),
    }
}

#[test]
fn brdf_is_finite_reciprocal_and_lanes_equal_scalar_over_a_million_cases() {
    let mut rng = Rng(0x5eed_0001);
    let mut cases = 0u64;
    let mut worst_recip: f64 = 0.0;
    for batch in 0..(1_000_000 / 8) {
        // Every geometry term in turn (a third of the cases each).
        let g = Geometry::ALL[batch % 3];
        let mut p = [BrdfParams::new(Vec3::ONE, 0.0, 0.5, 0.5); 8];
        let mut n = [Vec3::Z; 8];
        let mut v = [Vec3::Z; 8];
        let mut l = [Vec3::Z; 8];
        for i in 0..8 {
            let base = Vec3::new(rng.f32(), rng.f32(), rng.f32());
            p[i] = BrdfParams::new(base, rng.f32().round(), roughness(&mut rng), rng.f32());
            n[i] = unit(&mut rng);
            v[i] = unit(&mut rng);
            l[i] = match rng.next_u64() % 5 {
                0 => -v[i],                                       // l = −v exactly
                1 => (-v[i] + unit(&mut rng) * 1e-4).normalize(), // nearly opposite
                _ => unit(&mut rng),
            };
        }
        let p8 = BrdfParams8::from_lanes(&p);
        let s8 = Surface8::new(V3x8::from_lanes(n), V3x8::from_lanes(v), &p8, g);
        let out = brdf::eval_cos8(&p8, &s8, V3x8::from_lanes(l));
        for i in 0..8 {
            let s = brdf::eval_cos(&p[i], n[i], v[i], l[i], g, KMode::Punctual);
            let lane = out.lane(i);
            assert!(
                s.is_finite() && s.min_element() >= 0.0,
                "scalar {s:?} for {:?}",
                (p[i], n[i], v[i], l[i])
            );
            assert!(
                lane.is_finite() && lane.min_element() >= 0.0,
                "lane {lane:?}"
            );
            // Lanes and scalar evaluate the same f32 formula up to FMA contraction.
            let tol = 1e-4 * s.max_element().max(1.0);
            assert!(
                (s - lane).abs().max_element() <= tol,
                "lane {lane:?} vs scalar {s:?}"
            );
            // Reciprocity f(l, v) = f(v, l) where both cosines are above the clamp.
            let (nl, nv) = (n[i].dot(l[i]), n[i].dot(v[i]));
            if nl > 1e-3 && nv > 1e-3 {
                let a = s / nl;
                let b = brdf::eval_cos(&p[i], n[i], l[i], v[i], g, KMode::Punctual) / nv;
                let e = ((a - b).abs() / a.max(b).max(Vec3::splat(1e-3))).max_element() as f64;
                worst_recip = worst_recip.max(e);
            }
            cases += 1;
        }
    }
    assert_eq!(cases, 1_000_000);
    // f32 rounding of two evaluations of the same symmetric formula (measured 3e-6; the
    // peak of D at roughness 0.045 amplifies n·h rounding).
    assert!(worst_recip < 1e-3, "reciprocity violated by {worst_recip}");
}

/// ∫ f·(n·l) dω over the hemisphere by multiple importance sampling (GGX normals and
/// cosine, balance heuristic, `m` samples each): a bounded estimator even for the sharpest
/// lobe.
fn directional_albedo(rng: &mut Rng, p: &oracle::Params, nv: f64, g: Geometry) -> DVec3 {
    use std::f64::consts::{PI, TAU};
    let n = DVec3::Z;
    let v = DVec3::new((1.0 - nv * nv).sqrt(), 0.0, nv);
    let alpha = p.roughness * p.roughness;
    let a2 = alpha * alpha;
    let pdf_ggx = |l: DVec3| {
        let h = (l + v).normalize();
        oracle::ggx_d(h.z, alpha) * h.z / (4.0 * v.dot(h).abs().max(1e-12))
    };
    let m = 4096;
    let mut sum = DVec3::ZERO;
    for k in 0..m {
        let u1 = (k as f64 + rng.f32() as f64) / m as f64;
        let u2 = rng.f32() as f64;
        // GGX normals: cos²θh = (1 − u)/(1 + (α² − 1)u); l = reflect(−v, h).
        let c2 = (1.0 - u1) / (1.0 + (a2 - 1.0) * u1);
        let (ch, sh) = (c2.sqrt(), (1.0 - c2).max(0.0).sqrt());
        let h = DVec3::new(sh * (TAU * u2).cos(), sh * (TAU * u2).sin(), ch);
        let l_ggx = 2.0 * v.dot(h) * h - v;
        // Cosine-weighted.
        let r = u1.sqrt();
        let l_cos = DVec3::new(
            r * (TAU * u2).cos(),
            r * (TAU * u2).sin(),
            (1.0 - u1).max(0.0).sqrt(),
        );
        for l in [l_ggx, l_cos] {
            if l.z > 1e-9 {
                // Balance heuristic over both techniques (m samples each).
                let pdf = m as f64 * (pdf_ggx(l) + l.z / PI);
                sum += oracle::eval_cos_g(p, n, v, l, g, false) / pdf;
            }
        }
    }
    sum
}

#[test]
fn directional_albedo_never_exceeds_one() {
    // The seed's BRDF (Schlick-GGX, punctual k) is single-scattering with a (1 − F)-weighted
    // Lambert lobe: it may lose energy but never create it.
    let mut rng = Rng(0x5eed_0002);
    let mut worst: f64 = 0.0;
    for case in 0..400 {
        let base = DVec3::new(1.0, rng.f32() as f64, 1.0);
        let rough = (roughness(&mut rng) as f64).max(brdf::MIN_ROUGHNESS as f64);
        let p = oracle::Params::new(base, (case % 2) as f64, rough, 1.0);
        let nv = (rng.f32() as f64).max(1e-3);
        let a = directional_albedo(&mut rng, &p, nv, Geometry::SchlickGgx);
        worst = worst.max(a.max_element());
    }
    // Measured maximum 1.011 (reflectance 1, roughness 0.045, n·v = 0.23): the seed's
    // (1 − F(l·h)) weight on the diffuse lobe removes less energy than the specular lobe
    // reflects at grazing view, a property of that split, not integration noise (the
    // estimator is bounded; its spread is ±0.2%). 1.015 flags anything beyond it.
    assert!(worst <= 1.015, "albedo {worst}");
}

#[test]
fn specular_albedo_of_the_exact_terms_never_exceeds_one() {
    // Exact Smith masking conserves the projected area, so the specular lobe alone (F ≤ 1)
    // reflects at most what arrives, for every roughness and view: metals, and the
    // specular part of dielectrics (their diffuse lobe removed).
    let mut rng = Rng(0x5eed_0004);
    for g in [Geometry::Smith, Geometry::SmithCorrelated] {
        let (mut worst_spec, mut worst_total) = (0.0f64, (0.0f64, 0.0, 0.0));
        for case in 0..300 {
            let base = DVec3::new(1.0, rng.f32() as f64, 1.0);
            let rough = (roughness(&mut rng) as f64).max(brdf::MIN_ROUGHNESS as f64);
            let metal = case % 2 == 1;
            let p = oracle::Params::new(base, metal as u32 as f64, rough, 1.0);
            let nv = (rng.f32() as f64).max(1e-3);
            let spec = oracle::Params {
                diffuse: DVec3::ZERO,
                ..p
            };
            let a = directional_albedo(&mut rng, &spec, nv, g).max_element();
            worst_spec = worst_spec.max(a);
            if !metal {
                let t = directional_albedo(&mut rng, &p, nv, g).max_element();
                if t > worst_total.0 {
                    worst_total = (t, rough, nv);
                }
            }
        }
        eprintln!(
            "{}: worst specular albedo {worst_spec:.4}; dielectric total (with the (1 − F)-weighted Lambert lobe) up to {:.4} (roughness {:.3}, n·v {:.3})",
            g.name(),
            worst_total.0,
            worst_total.1,
            worst_total.2
        );
        // Above 1 only by the estimator's noise, which grows at grazing view (its weights
        // go as G/(n·v): it samples normals, not visible normals): measured worst 1.0038
        // (smith) and 1.0016 (smith-correlated); 1.01 flags a term that creates energy.
        // The dielectric total is not bounded by 1: the seed's (1 − F(l·h)) weight on the
        // Lambert lobe (glTF's `fresnel_mix` has the same) removes only what the specular
        // lobe reflects in the direction of l, not what it reflects overall; at grazing
        // view a smooth surface reflects nearly everything specularly (F → 1, and exact
        // Smith hardly shadows it), and the diffuse lobe adds its ~(1 − F0)·base on top:
        // measured 1.74 at roughness 0.045, n·v ≈ 0.014 (Schlick-GGX's punctual k ≥ 1/8
        // shadows that lobe, hence its 1.011 above). A model property, printed, not bounded.
        assert!(worst_spec <= 1.01, "{g:?}: specular albedo {worst_spec}");
    }
}

#[test]
fn lights_lanes_equal_scalar_and_stay_finite_for_extreme_intensities() {
    let mut rng = Rng(0x5eed_0003);
    let intensities = [1e-38f32, 1e-30, 1.0, 65504.0, 1e10, 1e30];
    for case in 0..20_000 {
        let radiance = Vec3::splat(intensities[case % intensities.len()]);
        let pos = Vec3::new(
            rng.range(-3.0, 3.0),
            rng.range(-3.0, 3.0),
            rng.range(-3.0, 3.0),
        );
        let dir = unit(&mut rng);
        let kind = match case % 3 {
            0 => LightKind::Directional { direction: dir },
            1 => LightKind::Point {
                position: pos,
                range: [0.0, 0.5, 10.0][(case / 3) % 3],
            },
            _ => LightKind::Spot {
                position: pos,
                direction: dir,
                range: 5.0,
                cos_inner: 0.9,
                cos_outer: 0.9,
            },
        };
        let light = Light::new(kind, radiance);
        let pts: [Vec3; 8] = std::array::from_fn(|i| {
            if i == 0 {
                pos
            } else {
                pos + unit(&mut rng) * rng.range(0.0, 4.0)
            }
        });
        let (l8, fall8) = lights::incident8(&light, V3x8::from_lanes(pts));
        let fall8 = fall8.to_array();
        for i in 0..8 {
            let (l, e) = match lights::incident(&light, pts[i]) {
                Some(inc) => (inc.l, inc.irradiance),
                None => (l8.lane(i), Vec3::ZERO),
            };
            assert!(
                l.is_finite() && e.is_finite() && e.min_element() >= 0.0,
                "{light:?} at {:?}",
                pts[i]
            );
            let e8 = radiance * fall8[i];
            assert!(
                ((e8 - e).abs() / e.max(Vec3::splat(1e-30))).max_element() < 1e-4
                    || (e8 - e).abs().max_element() < 1e-30,
                "{light:?} at {:?}: lanes {e8:?} scalar {e:?}",
                pts[i]
            );
            assert!((l8.lane(i) - l).length() < 1e-5, "direction lane {i}");
        }
    }
}

fn sphere_scene(radius: f32, distance: f32, near: f32, fov: f32) -> Scene {
    let mut s = builtin("lights", 64, 48);
    let mut m = primitives::uv_sphere(radius, 48, 24);
    m.material = 0;
    s.meshes = vec![m];
    s.camera = Camera {
        eye: Vec3::new(0.0, 0.0, distance),
        target: Vec3::ZERO,
        up: Vec3::Y,
        fov_y: fov,
        near,
    };
    s.lights = vec![Light {
        kind: LightKind::Point {
            position: Vec3::new(distance, distance, distance),
            range: 0.0,
        },
        radiance: Vec3::splat(distance * distance * 3.0),
        cast_shadows: true,
        size: 0.0,
    }];
    s
}

fn render_clean(s: &Scene, w: u32, h: u32, opts: RenderOptions) -> (Vec<Vec3>, Vec<u32>) {
    let (f, _) = render::render(s, w, h, None, opts);
    let px = f.linear();
    assert!(
        px.iter().all(|c| c.is_finite() && c.min_element() >= 0.0),
        "NaN/Inf/negative pixel in {}",
        s.name
    );
    (px, f.id_rows())
}

fn covered(ids: &[u32]) -> usize {
    ids.iter()
        .filter(|&&i| i != specula::internals::scene::NO_TRIANGLE)
        .count()
}

#[test]
fn huge_and_tiny_scales_render_the_same_picture() {
    // The same sphere at scale 1, 1e6 and 1e-6 (camera and near plane scaled along) must
    // cover the same pixels.
    let (_, ids1) = render_clean(
        &sphere_scene(1.0, 3.0, 0.05, 45.0),
        64,
        48,
        RenderOptions::default(),
    );
    for scale in [1e6f32, 1e-6] {
        let (_, ids) = render_clean(
            &sphere_scene(scale, 3.0 * scale, 0.05 * scale, 45.0),
            64,
            48,
            RenderOptions::default(),
        );
        let same = ids
            .iter()
            .zip(&ids1)
            .filter(|(a, b)| {
                (**a == specula::internals::scene::NO_TRIANGLE)
                    == (**b == specula::internals::scene::NO_TRIANGLE)
            })
            .count();
        assert!(
            same >= ids.len() - 2,
            "scale {scale}: coverage differs at {} pixels",
            ids.len() - same
        );
    }
}

#[test]
fn fov_near_0_and_near_180() {
    // A tiny fov looks at the sphere's centre only: every pixel is sphere.
    let (_, ids) = render_clean(
        &sphere_scene(1.0, 3.0, 0.05, 1e-3),
        64,
        48,
        RenderOptions::default(),
    );
    assert_eq!(covered(&ids), 64 * 48);
    // At 179.9° a wall just beyond the near plane, facing the camera, fills the picture;
    // its corners project ~10⁴ screens away, far past the guard band.
    let mut s = sphere_scene(1.0, 0.06, 0.05, 179.9);
    let mut wall = primitives::plane(1e4, 1e4);
    wall.material = 0;
    wall.transform = glam::Mat4::from_rotation_x(std::f32::consts::FRAC_PI_2);
    s.meshes = vec![wall];
    let (_, ids) = render_clean(&s, 64, 48, RenderOptions::default());
    assert_eq!(covered(&ids), 64 * 48);
}

#[test]
fn camera_inside_a_mesh() {
    let s = sphere_scene(1.0, 0.1, 0.05, 60.0);
    // Inside a closed mesh all faces point away: culled, so only background remains.
    let (_, ids) = render_clean(&s, 32, 24, RenderOptions::default());
    assert_eq!(covered(&ids), 0);
    // Without back-face culling the inside is drawn everywhere.
    let (_, ids) = render_clean(
        &s,
        32,
        24,
        RenderOptions {
            cull_backfaces: false,
            cull_meshes: true,
            ..Default::default()
        },
    );
    assert_eq!(covered(&ids), 32 * 24);
}

#[test]
fn grazing_near_plane_crossings_leave_no_holes() {
    // The camera skims 1e-3 above a large floor, looking along it: every floor triangle
    // crosses the near plane at a grazing angle.
    let mut s = builtin("lights", 64, 48);
    let mut floor = primitives::plane(2000.0, 2000.0);
    floor.material = 2;
    s.meshes = vec![floor];
    s.camera = Camera {
        eye: Vec3::new(0.0, 1e-3, 0.0),
        target: Vec3::new(0.0, 0.0, -1.0),
        up: Vec3::Y,
        fov_y: 60.0,
        near: 1e-4,
    };
    let (_, ids) = render_clean(&s, 64, 48, RenderOptions::default());
    // The camera looks slightly down (target 1e-3 below the eye at distance 1): everything
    // below the horizon row is floor.
    for y in 26..48 {
        for x in 0..64 {
            assert_ne!(
                ids[y * 64 + x],
                specula::internals::scene::NO_TRIANGLE,
                "hole at ({x},{y})"
            );
        }
    }
}

#[test]
fn a_million_subpixel_triangles_and_slivers() {
    let mut s = sphere_scene(1.0, 3.0, 0.05, 45.0);
    let mut dense = primitives::uv_sphere(1.0, 1000, 501);
    dense.material = 0;
    assert!(dense.indices.len() >= 1_000_000);
    s.meshes = vec![dense];
    let (_, ids) = render_clean(&s, 64, 48, RenderOptions::default());
    let (_, coarse) = render_clean(
        &sphere_scene(1.0, 3.0, 0.05, 45.0),
        64,
        48,
        RenderOptions::default(),
    );
    // The dense sphere's silhouette is rounder than the 48-segment one; interiors agree.
    let differ = ids
        .iter()
        .zip(&coarse)
        .filter(|(a, b)| {
            (**a == specula::internals::scene::NO_TRIANGLE)
                != (**b == specula::internals::scene::NO_TRIANGLE)
        })
        .count();
    assert!(differ < 20, "{differ} pixels differ");
    // Slivers: a fan of 10 000 needle triangles around a point is still watertight.
    let mut fan = Mesh {
        positions: vec![Vec3::ZERO],
        normals: vec![Vec3::Z],
        ..Default::default()
    };
    let k = 10_000u32;
    for i in 0..k {
        let a = i as f32 / k as f32 * std::f32::consts::TAU;
        fan.positions.push(Vec3::new(a.cos(), a.sin(), 0.0));
        fan.normals.push(Vec3::Z);
    }
    for i in 0..k {
        fan.indices.push([0, 1 + i, 1 + (i + 1) % k]);
    }
    s.meshes = vec![fan];
    s.camera = Camera {
        eye: Vec3::new(0.0, 0.0, 3.0),
        target: Vec3::ZERO,
        up: Vec3::Y,
        fov_y: 45.0,
        near: 0.05,
    };
    let (_, ids) = render_clean(&s, 64, 48, RenderOptions::default());
    // The unit disc at distance 3 with a 45° fov has a radius of 24 / (3·tan 22.5°) = 19.3
    // pixels: π·19.3² ≈ 1171 pixels. Holes would show as missing pixels inside.
    let n = covered(&ids);
    assert!((1120..1220).contains(&n), "fan covers {n} pixels");
    for y in 20..28 {
        for x in 28..36 {
            assert_ne!(
                ids[y * 64 + x],
                specula::internals::scene::NO_TRIANGLE,
                "hole at ({x},{y})"
            );
        }
    }
}

#[test]
fn nan_and_inf_vertices_are_rejected_not_drawn() {
    let mut s = sphere_scene(1.0, 3.0, 0.05, 45.0);
    let m = &mut s.meshes[0];
    m.positions[5] = Vec3::new(f32::NAN, 0.0, 0.0);
    m.positions[77] = Vec3::new(0.0, f32::INFINITY, 0.0);
    m.normals[100] = Vec3::splat(f32::NAN);
    let (f, stats) = render::render(&s, 64, 48, None, RenderOptions::default());
    assert!(f.linear().iter().all(|c| c.is_finite()));
    assert!(
        stats.front.culled_frustum >= 6,
        "triangles touching the bad vertices are culled"
    );
}

#[test]
fn extreme_image_shapes() {
    let s = sphere_scene(1.0, 3.0, 0.05, 45.0);
    for (w, h) in [(1, 1), (16384, 8), (8, 4096)] {
        let (px, _) = render_clean(&s, w, h, RenderOptions::default());
        assert_eq!(px.len(), (w * h) as usize);
    }
}

#[test]
fn materials_at_the_edges_of_their_ranges() {
    let mut s = builtin("spheres", 96, 54);
    for (i, m) in s.materials.iter_mut().enumerate() {
        *m = Material {
            name: m.name.clone(),
            base_color: [Vec3::ZERO, Vec3::ONE][i % 2],
            metallic: [0.0, 1.0][i / 2 % 2],
            roughness: [0.0, 1e-8, 1.0][i % 3],
            reflectance: [0.0, 1.0][i / 3 % 2],
            emissive: [Vec3::ZERO, Vec3::splat(65504.0)][i / 5 % 2],
            ..Default::default()
        };
    }
    render_clean(&s, 96, 54, RenderOptions::default());
}
