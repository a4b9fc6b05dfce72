//! Multisampling: the standard sample positions, coverage per sample (exact against a
//! point-in-triangle oracle, watertight on shared edges), the coverage resolve (no seam on
//! a shared edge, less edge error than the single sample), and the guarantees every frame
//! keeps: the default is unchanged, skips on/off and 1/2 threads give the same bits.

use crate::common::{Rng, builtin};
use glam::{Mat4, Vec2, Vec3, Vec4};
use specula::internals::env::ibl::{Ibl, IblSettings};
use specula::internals::raster::bin::{self, FrontOptions, Grid};
use specula::internals::raster::msaa;
use specula::internals::raster::tile;
use specula::internals::raster::transform::Vertices;
use specula::internals::render::{self, RenderOptions};
use specula::internals::scene::{EnvSource, Material, Mesh, Scene};
use specula::internals::shade::ImageLight;
use specula::internals::simd::{F8, V3x8};

const W: u32 = 96;
const H: u32 = 80;

fn clip_of(p: Vec2) -> Vec4 {
    Vec4::new(
        p.x / W as f32 * 2.0 - 1.0,
        1.0 - p.y / H as f32 * 2.0,
        0.5,
        1.0,
    )
}

/// Order a screen triangle (y down) as a front face.
fn front(a: Vec2, b: Vec2, c: Vec2) -> [Vec2; 3] {
    if (b - a).perp_dot(c - a) < 0.0 {
        [a, b, c]
    } else {
        [a, c, b]
    }
}

/// Some(true) inside, Some(false) outside, None within 0.01 px of an edge (vertices snap
/// to 1/256 px).
fn inside_convex(poly: &[Vec2], p: Vec2) -> Option<bool> {
    let mut sign = 0.0f32;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let e = (b - a).perp_dot(p - a) / (b - a).length();
        if e.abs() < 1e-2 {
            return None;
        }
        if sign == 0.0 {
            sign = e.signum();
        } else if e.signum() != sign {
            return Some(false);
        }
    }
    Some(true)
}

/// Per sample plane, how many triangles cover each sample (row-major), with the frame's
/// multisampled front end and tile rasterizer, no depth test.
fn sample_counts(tris: &[[Vec2; 3]], samples: u32) -> Vec<Vec<u32>> {
    let pos = msaa::positions(samples);
    let clip: Vec<Vec4> = tris.iter().flatten().map(|p| clip_of(*p)).collect();
    let n = clip.len();
    let mesh = Mesh {
        positions: vec![Vec3::ZERO; n],
        normals: vec![Vec3::Z; n],
        indices: (0..tris.len() as u32)
            .map(|i| [3 * i, 3 * i + 1, 3 * i + 2])
            .collect(),
        ..Default::default()
    };
    let verts = Vertices {
        clip,
        world: vec![Vec3::ZERO; n],
        normal: vec![Vec3::Z; n],
        tangent: Vec::new(),
    };
    let grid = Grid::new(W, H);
    let binned = bin::front_end(
        &[mesh],
        &[Some(verts)],
        grid,
        FrontOptions {
            msaa: samples > 1,
            ..Default::default()
        },
    );
    let mut counts = vec![vec![0u32; (W * H) as usize]; pos.len()];
    let mut ctr = tile::RasterCounters::default();
    for t in 0..grid.tiles() {
        let rect = grid.rect(t);
        for chunk in &binned.chunks {
            for &i in chunk.tile_items(t) {
                tile::raster_tri_ms(
                    &chunk.tris[i as usize],
                    rect,
                    pos,
                    &mut ctr,
                    None,
                    |y, x, masks, _| {
                        for (s, plane) in counts.iter_mut().enumerate() {
                            for lane in 0..8 {
                                if masks[s] >> lane & 1 == 1 {
                                    plane[(y * W + x + lane) as usize] += 1;
                                }
                            }
                        }
                    },
                );
            }
        }
    }
    counts
}

fn sample_point(x: u32, y: u32, (ox, oy): (i32, i32)) -> Vec2 {
    Vec2::new(
        x as f32 + 0.5 + ox as f32 / 16.0,
        y as f32 + 0.5 + oy as f32 / 16.0,
    )
}

#[test]
fn sample_positions_are_the_standard_patterns() {
    assert_eq!(msaa::positions(1), &[(0, 0)]);
    assert_eq!(msaa::positions(4), &[(-2, -6), (6, -2), (-6, 2), (2, 6)]);
    assert_eq!(
        msaa::positions(8),
        &[
            (1, -3),
            (-1, 3),
            (5, 1),
            (-3, -5),
            (-5, 5),
            (-7, -1),
            (3, 7),
            (7, -7)
        ]
    );
    for n in [4, 8] {
        let p = msaa::positions(n);
        // Inside the pixel, centred (the standard patterns sum to zero), all distinct.
        assert!(p.iter().all(|&(x, y)| x.abs() < 8 && y.abs() < 8));
        assert_eq!(p.iter().map(|q| q.0).sum::<i32>(), 0);
        assert_eq!(p.iter().map(|q| q.1).sum::<i32>(), 0);
        for i in 0..p.len() {
            assert!(!p[..i].contains(&p[i]));
        }
    }
    for ok in [1, 4, 8] {
        assert_eq!(msaa::check(ok), Ok(ok));
    }
    for bad in [0, 2, 3, 16] {
        assert_eq!(
            msaa::check(bad),
            Err(format!("msaa = {bad} must be 1, 4 or 8"))
        );
    }
}

#[test]
fn each_sample_of_a_known_triangle_is_covered_as_the_oracle_says() {
    let mut rng = Rng(11);
    for samples in [4, 8] {
        let pos = msaa::positions(samples);
        for _ in 0..40 {
            let t = front(
                Vec2::new(rng.range(-10.0, 106.0), rng.range(-10.0, 90.0)),
                Vec2::new(rng.range(-10.0, 106.0), rng.range(-10.0, 90.0)),
                Vec2::new(rng.range(-10.0, 106.0), rng.range(-10.0, 90.0)),
            );
            let counts = sample_counts(&[t], samples);
            for y in 0..H {
                for x in 0..W {
                    for (s, &o) in pos.iter().enumerate() {
                        let n = counts[s][(y * W + x) as usize];
                        match inside_convex(&t, sample_point(x, y, o)) {
                            Some(true) => assert_eq!(n, 1, "{samples}x: ({x},{y}) s{s} missed"),
                            Some(false) => assert_eq!(n, 0, "{samples}x: ({x},{y}) s{s} extra"),
                            None => assert!(n <= 1),
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn a_known_triangle_covers_the_expected_samples_per_pixel() {
    // Right triangle (10, 10), (30, 10), (10, 30) pixels, legs along pixel edges: a pixel
    // wholly inside has all its samples covered, one wholly outside none; the hypotenuse
    // x + y = 40 crosses pixel (19, 20) through its centre, so its covered samples are
    // those with ox + oy < 0 (4×: 2 of 4), plus, for a sample exactly on the line
    // (ox + oy = 0: the 8× pattern's (−5, 5)), what the top-left rule says: the hypotenuse
    // has its interior to the upper left, neither a top nor a left edge, so not covered.
    let t = front(
        Vec2::new(10.0, 10.0),
        Vec2::new(30.0, 10.0),
        Vec2::new(10.0, 30.0),
    );
    for samples in [4u32, 8] {
        let counts = sample_counts(&[t], samples);
        let pos = msaa::positions(samples);
        let at = |x: u32, y: u32| -> u32 { counts.iter().map(|c| c[(y * W + x) as usize]).sum() };
        assert_eq!(at(12, 12), samples, "interior pixel");
        assert_eq!(at(5, 5), 0, "outside pixel");
        let want = pos.iter().filter(|&&(ox, oy)| ox + oy < 0).count() as u32;
        assert_eq!(at(19, 20), want, "{samples}x edge pixel");
        assert_eq!(want, samples / 2 - (samples == 8) as u32);
        // In total: 200 px² of area, times the samples per pixel, within the samples of the
        // ~28 edge pixels the legs' top-left rule and the diagonal decide.
        let total: u32 = counts.iter().map(|c| c.iter().sum::<u32>()).sum();
        let expect = 200 * samples;
        assert!(
            total.abs_diff(expect) <= 30 * samples,
            "{samples}x: {total} samples covered, area says {expect}"
        );
    }
}

#[test]
fn two_triangles_sharing_an_edge_cover_each_sample_once() {
    let mut rng = Rng(5);
    for samples in [4u32, 8] {
        let pos = msaa::positions(samples);
        for _ in 0..60 {
            let c = Vec2::new(rng.range(20.0, 76.0), rng.range(20.0, 60.0));
            let r = rng.range(5.0, 19.0);
            let q: Vec<Vec2> = (0..4)
                .map(|i| {
                    let a = (i as f32 + rng.range(-0.4, 0.4)) * std::f32::consts::FRAC_PI_2;
                    c + Vec2::new(a.cos(), a.sin()) * r
                })
                .collect();
            let counts =
                sample_counts(&[front(q[0], q[1], q[2]), front(q[0], q[2], q[3])], samples);
            for y in 0..H {
                for x in 0..W {
                    for (s, &o) in pos.iter().enumerate() {
                        let n = counts[s][(y * W + x) as usize];
                        assert!(n <= 1, "({x},{y}) sample {s} covered {n} times");
                        match inside_convex(&q, sample_point(x, y, o)) {
                            Some(true) => assert_eq!(n, 1, "hole at ({x},{y}) sample {s}"),
                            Some(false) => assert_eq!(n, 0, "({x},{y}) sample {s} outside"),
                            None => {}
                        }
                    }
                }
            }
        }
    }
}

/// A scene of one emissive quad (two triangles sharing a diagonal) rotated by `angle`
/// degrees in the image plane, on a black background, no lights: every covered pixel's
/// radiance is the emission, so coverage is all an image shows.
fn quad_scene(w: u32, h: u32, angle: f32, emission: Vec3) -> Scene {
    let mut s = builtin("spheres", w, h);
    s.lights.clear();
    s.environment.source = EnvSource::Color(Vec3::ZERO);
    s.environment.background = true;
    s.materials = vec![Material {
        name: "glow".into(),
        base_color: Vec3::ZERO,
        emissive: emission,
        reflectance: 0.0,
        ..Default::default()
    }];
    let (p, n) = (
        vec![
            Vec3::new(-1.0, -0.7, 0.0),
            Vec3::new(1.0, -0.7, 0.0),
            Vec3::new(1.0, 0.7, 0.0),
            Vec3::new(-1.0, 0.7, 0.0),
        ],
        vec![Vec3::Z; 4],
    );
    s.meshes = vec![Mesh {
        positions: p,
        normals: n,
        indices: vec![[0, 1, 2], [0, 2, 3]],
        material: 0,
        transform: Mat4::from_rotation_z(angle.to_radians()),
        ..Default::default()
    }];
    s.camera.eye = Vec3::new(0.0, 0.0, 3.0);
    s.camera.target = Vec3::ZERO;
    s.camera.up = Vec3::Y;
    s
}

fn render_opts(s: &Scene, ibl: Option<&Ibl>, opts: RenderOptions) -> Vec<Vec3> {
    let (w, h) = (s.image.width, s.image.height);
    render::render(s, w, h, ibl.map(|i| i as &dyn ImageLight), opts)
        .0
        .linear()
}

#[test]
fn a_shared_edge_resolves_without_seam_or_double_count() {
    let e = Vec3::new(1.0, 0.5, 0.25);
    for samples in [4, 8] {
        let s = quad_scene(128, 96, 13.0, e);
        let img = render_opts(
            &s,
            None,
            RenderOptions {
                msaa: samples,
                ..Default::default()
            },
        );
        let id = {
            let (w, h) = (s.image.width, s.image.height);
            render::render(
                &s,
                w,
                h,
                None,
                RenderOptions {
                    msaa: samples,
                    ..Default::default()
                },
            )
            .0
            .id_rows()
        };
        // Pixels next to the diagonal whose neighbours in both directions hold the two
        // triangles are wholly inside the quad: their samples split between the two
        // triangles, and their radiance must be the emission (coverage weights sum to 1).
        let (w, h) = (128usize, 96usize);
        let mut seam_pixels = 0;
        let mut worst = 0.0f32;
        for y in 2..h - 2 {
            for x in 2..w - 2 {
                let near: Vec<u32> = (0..5)
                    .flat_map(|j| (0..5).map(move |i| (x + i - 2, y + j - 2)))
                    .map(|(a, b)| id[b * w + a])
                    .collect();
                let inside = near.iter().all(|&i| i != u32::MAX);
                let mixed = near.contains(&0) && near.contains(&1);
                if inside && mixed {
                    seam_pixels += 1;
                    let c = img[y * w + x];
                    worst = worst.max(((c - e).abs() / e).max_element());
                }
            }
        }
        eprintln!("{samples}x: {seam_pixels} seam pixels, worst relative error {worst:e}");
        assert!(
            seam_pixels > 50,
            "{samples}x: only {seam_pixels} seam pixels"
        );
        // c·k/S + c·(S−k)/S in f32: a few ulps off c at most (measured: exactly c, 0).
        assert!(
            worst < 1e-6,
            "{samples}x: seam pixel off by {worst} (relative)"
        );
    }
}

/// Mean absolute difference of luminance-weighted radiance.
fn mean_err(a: &[Vec3], b: &[Vec3]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| ((*x - *y).abs().dot(Vec3::splat(1.0 / 3.0))) as f64)
        .sum::<f64>()
        / a.len() as f64
}

#[test]
fn msaa_brings_a_high_contrast_edge_towards_the_supersampled_image() {
    let s = quad_scene(128, 96, 17.0, Vec3::ONE);
    let with = |msaa: u32, ssaa: u32| {
        render_opts(
            &s,
            None,
            RenderOptions {
                msaa,
                ssaa,
                ..Default::default()
            },
        )
    };
    let reference = with(1, 4);
    let e1 = mean_err(&with(1, 1), &reference);
    let e4 = mean_err(&with(4, 1), &reference);
    let e8 = mean_err(&with(8, 1), &reference);
    eprintln!("edge error vs ssaa 4: msaa1 {e1:.5}, msaa4 {e4:.5}, msaa8 {e8:.5}");
    // Measured: msaa1 0.00454, msaa4 0.00173, msaa8 0.00123 (a white quad on black,
    // 128×96, mean |Δ| of linear radiance against ssaa 4): 4× cuts the single sample's
    // edge error by 2.6× (ratio 0.38), 8× by 3.7× (0.71 of 4×'s).
    assert!(e4 < 0.5 * e1, "msaa 4 {e4} vs 1 {e1}");
    assert!(e8 < 0.9 * e4, "msaa 8 {e8} vs 4 {e4}");
}

fn small_ibl(s: &Scene) -> Option<Ibl> {
    specula::internals::env::needs_preparing(&s.environment).then(|| {
        Ibl::uncached(
            &s.environment,
            &IblSettings {
                face_size: 32,
                prefilter_samples: 64,
                ..Default::default()
            },
        )
        .unwrap()
    })
}

fn bits(v: &[Vec3]) -> Vec<u32> {
    v.iter()
        .flat_map(|c| c.to_array().map(f32::to_bits))
        .collect()
}

#[test]
fn msaa_with_skips_on_equals_skips_off_bit_for_bit() {
    for name in ["spheres", "textured", "many_lights", "suzanne"] {
        let s = builtin(name, 160, 90);
        let ibl = small_ibl(&s);
        for m in [4, 8] {
            let on = render_opts(
                &s,
                ibl.as_ref(),
                RenderOptions {
                    msaa: m,
                    ..RenderOptions::ALL_SKIPS
                },
            );
            let off = render_opts(
                &s,
                ibl.as_ref(),
                RenderOptions {
                    msaa: m,
                    ..RenderOptions::NO_SKIPS
                },
            );
            assert!(
                bits(&on) == bits(&off),
                "{name} msaa {m}: skips change pixels"
            );
            assert!(on.iter().all(|c| c.is_finite()), "{name}: non-finite pixel");
        }
    }
}

#[test]
fn msaa_is_bit_identical_with_one_and_two_threads() {
    for name in ["spheres", "textured"] {
        let s = builtin(name, 160, 90);
        let ibl = small_ibl(&s);
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| {
                    render_opts(
                        &s,
                        ibl.as_ref(),
                        RenderOptions {
                            msaa: 4,
                            ..Default::default()
                        },
                    )
                })
        };
        assert!(
            bits(&run(1)) == bits(&run(2)),
            "{name}: threads change pixels"
        );
    }
}

#[test]
fn msaa_changes_edge_pixels_only_and_the_default_is_one_sample() {
    assert_eq!(RenderOptions::default().msaa, 1);
    assert_eq!(RenderOptions::NO_SKIPS.msaa, 1);
    assert_eq!(builtin("spheres", 8, 8).image.msaa, 1);
    // Interior pixels (every sample on one triangle, and that triangle covers the centre)
    // take the single-sample path: identical bits. Only pixels on some edge may differ.
    let s = builtin("spheres", 160, 90);
    let ibl = small_ibl(&s);
    let (w, h) = (160, 90);
    let one = render::render(
        &s,
        w,
        h,
        ibl.as_ref().map(|i| i as &dyn ImageLight),
        Default::default(),
    );
    let four = render::render(
        &s,
        w,
        h,
        ibl.as_ref().map(|i| i as &dyn ImageLight),
        RenderOptions {
            msaa: 4,
            ..Default::default()
        },
    );
    let (a, b) = (one.0.linear(), four.0.linear());
    let ids = one.0.id_rows();
    let mut same_interior = 0;
    let mut differ = 0;
    for y in 1..h as usize - 1 {
        for x in 1..w as usize - 1 {
            let i = y * w as usize + x;
            let id = ids[i];
            let flat = [i - 1, i + 1, i - w as usize, i + w as usize]
                .iter()
                .all(|&j| ids[j] == id);
            if a[i] != b[i] {
                differ += 1;
                assert!(!flat, "interior pixel ({x},{y}) changed");
            } else if flat {
                same_interior += 1;
            }
        }
    }
    assert!(
        differ > 100 && same_interior > 1000,
        "{differ} {same_interior}"
    );
}

#[test]
fn resolve_lanes_match_the_scalar_resolve() {
    let mut rng = Rng(3);
    for samples in [4usize, 8] {
        for _ in 0..200 {
            let layers = 1 + (rng.next_u64() % samples as u64) as usize;
            let cs: Vec<[Vec3; 8]> = (0..layers)
                .map(|_| {
                    std::array::from_fn(|_| {
                        Vec3::new(
                            rng.range(0.0, 9.0),
                            rng.range(0.0, 1.0),
                            rng.range(0.0, 0.1),
                        )
                    })
                })
                .collect();
            let counts: Vec<[u8; 8]> = (0..layers)
                .map(|_| std::array::from_fn(|_| (rng.next_u64() % (samples as u64 + 1)) as u8))
                .collect();
            let mut acc = None;
            for k in 0..layers {
                let c = V3x8::new(
                    F8::from(cs[k].map(|v| v.x)),
                    F8::from(cs[k].map(|v| v.y)),
                    F8::from(cs[k].map(|v| v.z)),
                );
                acc = Some(msaa::resolve8(acc, c, counts[k], samples));
            }
            let acc = acc.unwrap();
            let (x, y, z) = (acc.x.to_array(), acc.y.to_array(), acc.z.to_array());
            for lane in 0..8 {
                let l: Vec<(Vec3, u8)> = (0..layers)
                    .map(|k| (cs[k][lane], counts[k][lane]))
                    .collect();
                let want = msaa::resolve(&l, samples);
                // The f64 oracle: Σ c·n/S.
                let exact: [f64; 3] = std::array::from_fn(|ch| {
                    l.iter()
                        .map(|(c, n)| c[ch] as f64 * *n as f64 / samples as f64)
                        .sum()
                });
                let got = Vec3::new(x[lane], y[lane], z[lane]);
                assert_eq!(got, want, "lane {lane}");
                for ch in 0..3 {
                    assert!((got[ch] as f64 - exact[ch]).abs() <= 1e-5 * (1.0 + exact[ch]));
                }
            }
        }
    }
}

#[test]
fn grouping_counts_each_sample_once_in_first_seen_order() {
    let tp = tile::TILE_PIXELS;
    let mut ids = vec![u32::MAX; 4 * tp];
    // Pixel 0: all four samples on triangle 7; pixel 1: 7, 9, 9, background.
    for s in 0..4 {
        ids[s * tp] = 7;
    }
    ids[1] = 7;
    ids[tp + 1] = 9;
    ids[2 * tp + 1] = 9;
    let p = msaa::group_span(&ids, 4, 0);
    assert_eq!(p.layers, 3);
    assert_eq!((p.ids[0][0], p.count[0][0]), (7, 4));
    assert_eq!(p.count[1][0], 0);
    assert_eq!((p.ids[0][1], p.count[0][1], p.first[0][1]), (7, 1, 0));
    assert_eq!((p.ids[1][1], p.count[1][1], p.first[1][1]), (9, 2, 1));
    assert_eq!(
        (p.ids[2][1], p.count[2][1], p.first[2][1]),
        (u32::MAX, 1, 3)
    );
    // Background-only pixels: one layer, all samples.
    assert_eq!((p.ids[0][5], p.count[0][5]), (u32::MAX, 4));
}

#[test]
fn hierarchical_depth_rejects_a_hidden_wall_per_sample() {
    // As tests/skips.rs: two screen-filling walls, the near one first; every block of the
    // far one is behind it, for every sample.
    let mut s = builtin("lights", 128, 64);
    let wall = |z: f32| {
        let mut m = specula::internals::scene::primitives::plane(100.0, 100.0);
        m.transform = Mat4::from_translation(Vec3::new(0.0, 0.0, z))
            * Mat4::from_rotation_x(std::f32::consts::FRAC_PI_2);
        m
    };
    s.camera.eye = Vec3::new(0.0, 0.0, 5.0);
    s.camera.target = Vec3::ZERO;
    s.meshes = vec![wall(0.0), wall(-1.0)];
    let blocks = (128 / 8) * (64 / 8);
    for m in [1, 4, 8] {
        let run = |o: RenderOptions| {
            let (f, st) = render::render(&s, 128, 64, None, RenderOptions { msaa: m, ..o });
            (bits(&f.linear()), st)
        };
        let (on, st) = run(RenderOptions::ALL_SKIPS);
        let (off, st_off) = run(RenderOptions::NO_SKIPS);
        eprintln!(
            "msaa {m}: {} of {blocks} blocks HiZ-rejected",
            st.raster.blocks_hiz_rejected
        );
        // Measured: 120 of 128 rejected at 1, 4 and 8 samples (the blocks on the near
        // wall's diagonal are covered by two triangles, each partly: no bound there).
        assert!(
            st.raster.blocks_hiz_rejected >= blocks - 16,
            "msaa {m}: {:?}",
            st.raster
        );
        assert_eq!(st_off.raster.blocks_hiz_rejected, 0);
        assert!(on == off, "msaa {m}: HiZ changed pixels");
    }
}

#[test]
fn bad_sample_counts_are_one_line_errors() {
    let run = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_specula"))
            .args(args)
            .output()
            .expect("run specula")
    };
    let o = run(&[
        "render", "spheres", "--width", "16", "--height", "16", "--msaa", "2",
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("msaa = 2 must be 1, 4 or 8"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    // The scene file's [image] msaa, named with the file.
    let d = crate::common::temp_dir("msaa_bad_toml");
    let f = d.join("scene.toml");
    std::fs::write(&f, "[camera]\neye = [0.0, 0.0, 3.0]\ntarget = [0.0, 0.0, 0.0]\nup = [0.0, 1.0, 0.0]\nfov_y = 40.0\n\n[image]\nwidth = 16\nheight = 16\nmsaa = 3\n").unwrap();
    let o = run(&[
        "render",
        f.to_str().unwrap(),
        "-o",
        d.join("x.png").to_str().unwrap(),
    ]);
    crate::common::assert_error(&o, &["scene.toml", "msaa = 3 must be 1, 4 or 8"]);
    // The library refuses it too.
    let p = specula::Prepared::new(builtin("lights", 8, 8)).unwrap();
    for msaa in [0, 2, 16] {
        let o = RenderOptions {
            msaa,
            ..Default::default()
        };
        let e = p.render_size(8, 8, &o).unwrap_err().to_string();
        assert!(
            e.contains(&format!("msaa = {msaa} must be 1, 4 or 8")),
            "{e}"
        );
    }
    let o = RenderOptions {
        msaa: 4,
        ..Default::default()
    };
    assert!(p.render_size(8, 8, &o).is_ok());
}

#[test]
fn the_wgpu_backend_refuses_eight_samples_with_one_line() {
    // The wgpu backend draws 1 or 4 samples per pixel (4: what every Vulkan device offers,
    // and lavapipe's only multisampled count); `--msaa 8` there is refused before any
    // device is opened.
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_specula"))
        .args([
            "render",
            "lights",
            "--width",
            "16",
            "--height",
            "16",
            "--backend",
            "wgpu",
            "--msaa",
            "8",
            "-o",
        ])
        .arg(crate::common::temp_dir("msaa_wgpu").join("x.png"))
        .output()
        .expect("run specula");
    crate::common::assert_error(&o, &["--msaa 8", "wgpu backend", "1 or 4", "--backend cpu"]);
}

/// A lit, non-emissive scene (the built-in `spheres`' lights, black environment) holding
/// `meshes`, viewed head-on from z = 3; materials: 0 grey, 1 reddish.
fn lit_scene(w: u32, h: u32, meshes: Vec<Mesh>) -> Scene {
    let mut s = builtin("spheres", w, h);
    s.environment.source = EnvSource::Color(Vec3::ZERO);
    s.environment.background = true;
    s.shadows = false;
    let mat = |name: &str, c: Vec3| Material {
        name: name.into(),
        base_color: c,
        roughness: 0.4,
        ..Default::default()
    };
    s.materials = vec![
        mat("grey", Vec3::splat(0.6)),
        mat("red", Vec3::new(0.8, 0.2, 0.1)),
    ];
    s.meshes = meshes;
    s.camera.eye = Vec3::new(0.0, 0.0, 3.0);
    s.camera.target = Vec3::ZERO;
    s.camera.up = Vec3::Y;
    s
}

/// A flat quad [-1, 1] × [-0.7, 0.7] at depth `z`, `nx × ny` cells of two triangles each,
/// shared vertices (normal +z), rotated by `angle` degrees in the image plane.
fn grid_quad(nx: u32, ny: u32, z: f32, angle: f32, material: u32) -> Mesh {
    let mut positions = Vec::new();
    for j in 0..=ny {
        for i in 0..=nx {
            positions.push(Vec3::new(
                -1.0 + 2.0 * i as f32 / nx as f32,
                -0.7 + 1.4 * j as f32 / ny as f32,
                z,
            ));
        }
    }
    let v = |i: u32, j: u32| j * (nx + 1) + i;
    let mut indices = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            indices.push([v(i, j), v(i + 1, j), v(i + 1, j + 1)]);
            indices.push([v(i, j), v(i + 1, j + 1), v(i, j + 1)]);
        }
    }
    Mesh {
        normals: vec![Vec3::Z; positions.len()],
        positions,
        indices,
        material,
        transform: Mat4::from_rotation_z(angle.to_radians()),
        ..Default::default()
    }
}

fn render_stats(s: &Scene, opts: RenderOptions) -> (Vec<Vec3>, Vec<u32>, render::Stats) {
    let (w, h) = (s.image.width, s.image.height);
    let (f, st) = render::render(s, w, h, None, opts);
    (f.linear(), f.id_rows(), st)
}

fn ms(samples: u32, exact: bool) -> RenderOptions {
    RenderOptions {
        msaa: samples,
        msaa_exact: exact,
        ..Default::default()
    }
}

#[test]
fn a_flat_quad_of_many_triangles_shades_once_per_pixel_and_equals_one_sample_inside() {
    // 24 × 16 cells over ~66 × 46 px: triangles of ~4 px, most pixels on an inner edge.
    let s = lit_scene(128, 96, vec![grid_quad(24, 16, 0.0, 9.0, 0)]);
    let (one, ids, st1) = render_stats(&s, Default::default());
    for samples in [4, 8] {
        let (merged, _, st) = render_stats(&s, ms(samples, false));
        let (_, _, stx) = render_stats(&s, ms(samples, true));
        eprintln!(
            "{samples}x: 1x visible {}, merged pairs {} ({} folded), exact pairs {}",
            st1.visible_pixels, st.visible_pixels, st.msaa_merged_pairs, stx.visible_pixels
        );
        // Exact: one shade per (pixel, triangle), many more than pixels (measured 4×: 5984
        // against 3298 at 1×, 1.81×). Merged: one per pixel the quad covers at some sample,
        // i.e. 1× plus the outline pixels whose centre misses the quad (measured: 3388, +2.7%).
        assert!(stx.visible_pixels as f64 > 1.3 * st1.visible_pixels as f64);
        assert!((st.visible_pixels as f64) < 1.06 * st1.visible_pixels as f64);
        assert_eq!(
            st.visible_pixels + st.msaa_merged_pairs,
            stx.visible_pixels,
            "every folded pair is one the exact mode shades"
        );
        // Inside the quad (a 5×5 neighbourhood of covered pixels) the merged frame is the
        // single-sample frame: one triangle of the plane shaded at the centre (bits may
        // differ where the centre's triangle is not sample 0's: the same plane evaluated
        // from another triangle's reference point; measured: 0, the same bits).
        let (w, h) = (128usize, 96usize);
        let (mut inside, mut worst) = (0, 0.0f32);
        for y in 2..h - 2 {
            for x in 2..w - 2 {
                let covered = (0..25).all(|k| ids[(y + k / 5 - 2) * w + x + k % 5 - 2] != u32::MAX);
                if covered {
                    inside += 1;
                    let (a, b) = (one[y * w + x], merged[y * w + x]);
                    worst = worst.max(((a - b).abs() / a.max(Vec3::splat(1e-6))).max_element());
                }
            }
        }
        eprintln!(
            "{samples}x: {inside} interior pixels, worst relative difference to 1x {worst:e}"
        );
        assert!(inside > 2000, "{inside}");
        assert!(
            worst < 1e-5,
            "{samples}x: interior differs from 1x by {worst}"
        );
    }
}

#[test]
fn silhouettes_creases_and_material_boundaries_keep_one_shade_per_triangle() {
    // Each case: a scene where no pixel's triangles are one surface, so the merged frame
    // must be the exact per-triangle frame bit for bit, with nothing folded.
    // One triangle at depth z, scaled about the view axis (a single triangle: nothing of
    // its own to fold).
    let tri = |z: f32, scale: f32| {
        let mut m = grid_quad(1, 1, z, 0.0, 0);
        m.indices.truncate(1);
        m.transform = Mat4::from_rotation_z(0.12) * Mat4::from_scale(Vec3::splat(scale));
        m
    };
    // Two triangles sharing an edge, with separate vertices whose normals differ (a crease).
    let mut crease = grid_quad(1, 1, 0.0, 11.0, 0);
    crease.positions = vec![
        Vec3::new(-1.0, -0.7, 0.0),
        Vec3::new(1.0, -0.7, 0.0),
        Vec3::new(1.0, 0.7, 0.0),
        Vec3::new(-1.0, -0.7, 0.0),
        Vec3::new(1.0, 0.7, 0.0),
        Vec3::new(-1.0, 0.7, 0.0),
    ];
    crease.normals = vec![
        Vec3::new(0.3, 0.0, 1.0).normalize(),
        Vec3::new(0.3, 0.0, 1.0).normalize(),
        Vec3::new(0.3, 0.0, 1.0).normalize(),
        Vec3::new(-0.3, 0.0, 1.0).normalize(),
        Vec3::new(-0.3, 0.0, 1.0).normalize(),
        Vec3::new(-0.3, 0.0, 1.0).normalize(),
    ];
    crease.indices = vec![[0, 1, 2], [3, 4, 5]];
    // The same two triangles with one shared vertex set but two materials.
    let two_materials = {
        let mut a = grid_quad(1, 1, 0.0, 11.0, 0);
        let mut b = a.clone();
        a.indices.truncate(1);
        b.indices.remove(0);
        b.material = 1;
        vec![a, b]
    };
    let cases: Vec<(&str, Vec<Mesh>)> = vec![
        // A small triangle in front of a large one: same material, bit-identical normals
        // (as instances of one mesh have), depth gap 25% (the depth guard).
        ("silhouette", vec![tri(0.0, 1.0), tri(0.75 / 0.4, 0.4)]),
        ("crease", vec![crease]),
        ("material boundary", two_materials),
    ];
    for (name, meshes) in cases {
        let s = lit_scene(128, 96, meshes);
        for samples in [4, 8] {
            let (merged, _, st) = render_stats(&s, ms(samples, false));
            let (exact, _, stx) = render_stats(&s, ms(samples, true));
            eprintln!(
                "{name} {samples}x: {} folded, {} vs {} pairs",
                st.msaa_merged_pairs, st.visible_pixels, stx.visible_pixels
            );
            assert_eq!(st.msaa_merged_pairs, 0, "{name} {samples}x: pairs folded");
            assert_eq!(st.visible_pixels, stx.visible_pixels);
            assert!(
                bits(&merged) == bits(&exact),
                "{name} {samples}x: merged frame differs from the exact one"
            );
            assert!(st.visible_pixels > 1000, "{name}: {}", st.visible_pixels);
        }
    }
}

#[test]
fn grouping_folds_same_surface_pairs_into_the_earlier_one() {
    let tp = tile::TILE_PIXELS;
    let mut ids = vec![u32::MAX; 4 * tp];
    let zc = vec![0.5f32; 4 * tp];
    // Pixel 0: 7, 8, 8, 9 with 8 ~ 7 (one surface) and 9 not; pixel 1: 7, 8, 7, 8.
    for (s, t) in [7, 8, 8, 9].into_iter().enumerate() {
        ids[s * tp] = t;
    }
    for (s, t) in [7, 8, 7, 8].into_iter().enumerate() {
        ids[s * tp + 1] = t;
    }
    let same = |a: u32, b: u32, _: f32, _: f32| (a.min(b), a.max(b)) == (7, 8);
    let p = msaa::group_span_merged(&ids, &zc, 4, 0, same);
    assert_eq!(p.merged, 2);
    assert_eq!(p.layers, 2);
    assert_eq!((p.ids[0][0], p.count[0][0]), (7, 3));
    assert_eq!((p.ids[1][0], p.count[1][0], p.first[1][0]), (9, 1, 3));
    assert_eq!((p.ids[0][1], p.count[0][1], p.count[1][1]), (7, 4, 0));
    // Without pixel 0's triangle 9 the fast path folds the span to one layer.
    ids[3 * tp] = 8;
    let p = msaa::group_span_merged(&ids, &zc, 4, 0, same);
    assert_eq!(
        (p.layers, p.merged, p.ids[0][0], p.count[0][0]),
        (1, 2, 7, 4)
    );
    // The exact grouping folds nothing.
    let p = msaa::group_span(&ids, 4, 0);
    assert_eq!((p.layers, p.merged), (2, 0));
}
