//! The path-traced reference: every sampler against its density (chi-square), the BVH
//! against brute force, and whole renders against answers known in closed form or by
//! deterministic quadrature of the f64 oracle BRDF.
//!
//! Tolerances: a render is compared within 4 standard errors (its own per-pixel estimate)
//! plus a small relative allowance that each test justifies where it is used.

use glam::{DVec3, Mat4, Vec3};
use specula::internals::brdf::oracle;
use specula::internals::brdf::sampling::*;
use specula::internals::env::EnvDistribution;
use specula::internals::env::{EnvMap, uv_to_dir};
use specula::internals::pathtrace::bvh::Bvh;
use specula::internals::pathtrace::rng::Rng;
use specula::internals::pathtrace::{
    PASS_SPP, ReferenceImage, ReferenceSettings, render_reference, run_reference,
};
use specula::internals::scene::primitives::{plane, uv_sphere};
use specula::internals::scene::*;
use std::f64::consts::PI;

// ---------------------------------------------------------------------------------------
// chi-square machinery (pbrt-v3's sampling tests)

/// ln Γ(x), Lanczos (g = 7, n = 9).
fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        return (PI / (PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = G[0];
    let t = x + 7.5;
    for (i, g) in G.iter().enumerate().skip(1) {
        a += g / (x + i as f64);
    }
    0.5 * (2.0 * PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Regularised upper incomplete gamma Q(a, x) (Numerical Recipes: series / continued
/// fraction).
fn gamma_q(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    let gln = ln_gamma(a);
    if x < a + 1.0 {
        let (mut ap, mut sum) = (a, 1.0 / a);
        let mut del = sum;
        for _ in 0..10_000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-15 {
                break;
            }
        }
        1.0 - sum * (-x + a * x.ln() - gln).exp()
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-15 {
                break;
            }
        }
        (-x + a * x.ln() - gln).exp() * h
    }
}

const THETA_BINS: usize = 20;
const PHI_BINS: usize = 40;
const SUB: usize = 40;
/// Significance of one chi-square test; every test below runs a handful, so the family-wise
/// false-rejection rate stays below 1% (and the seeds are fixed: a pass is reproducible).
const SIGNIFICANCE: f64 = 1e-3;

/// Histogram `n` directions from `sample` over (cos θ, φ) cells of the whole sphere (z up),
/// integrate `pdf` over each cell (SUB×SUB midpoint rule in (cos θ, φ), where dω = dcos dφ),
/// pool cells with expectation < 5 (pbrt), and return (chi², degrees of freedom, p-value).
/// Panics if a cell with zero expectation receives samples.
fn chi2(
    name: &str,
    n: usize,
    mut sample: impl FnMut(&mut Rng) -> Option<Vec3>,
    pdf: impl Fn(Vec3) -> f32,
) -> f64 {
    let mut rng = Rng::new(0x5eed, name.len() as u64);
    let mut obs = vec![0f64; THETA_BINS * PHI_BINS];
    for _ in 0..n {
        let Some(d) = sample(&mut rng) else { continue };
        assert!(
            d.is_finite() && (d.length() - 1.0).abs() < 1e-3,
            "{name}: sample {d} is not a unit vector"
        );
        let ct = d.z.clamp(-1.0, 1.0) as f64;
        let phi = (d.y as f64).atan2(d.x as f64).rem_euclid(2.0 * PI);
        let i = (((ct + 1.0) / 2.0 * THETA_BINS as f64) as usize).min(THETA_BINS - 1);
        let j = ((phi / (2.0 * PI) * PHI_BINS as f64) as usize).min(PHI_BINS - 1);
        obs[i * PHI_BINS + j] += 1.0;
    }
    let mut exp = vec![0f64; THETA_BINS * PHI_BINS];
    let (dc, dp) = (2.0 / THETA_BINS as f64, 2.0 * PI / PHI_BINS as f64);
    for i in 0..THETA_BINS {
        for j in 0..PHI_BINS {
            let mut s = 0.0;
            for a in 0..SUB {
                for b in 0..SUB {
                    let ct = -1.0 + dc * (i as f64 + (a as f64 + 0.5) / SUB as f64);
                    let phi = dp * (j as f64 + (b as f64 + 0.5) / SUB as f64);
                    let st = (1.0 - ct * ct).max(0.0).sqrt();
                    let d = Vec3::new((st * phi.cos()) as f32, (st * phi.sin()) as f32, ct as f32);
                    s += pdf(d) as f64;
                }
            }
            exp[i * PHI_BINS + j] = s * dc * dp / (SUB * SUB) as f64 * n as f64;
        }
    }
    let mut cells: Vec<(f64, f64)> = obs.iter().copied().zip(exp.iter().copied()).collect();
    for (k, &(o, e)) in cells.iter().enumerate() {
        assert!(
            !(e == 0.0 && o > 0.0),
            "{name}: {o} samples in cell {k} where the pdf is 0"
        );
    }
    cells.sort_by(|a, b| a.1.total_cmp(&b.1));
    let (mut pooled_o, mut pooled_e, mut stat, mut bins) = (0.0, 0.0, 0.0, 0usize);
    for (o, e) in cells {
        if e == 0.0 {
            continue;
        }
        if e < 5.0 {
            pooled_o += o;
            pooled_e += e;
            continue;
        }
        stat += (o - e) * (o - e) / e;
        bins += 1;
    }
    if pooled_e > 0.0 {
        stat += (pooled_o - pooled_e) * (pooled_o - pooled_e) / pooled_e;
        bins += 1;
    }
    let df = bins - 1;
    let p = gamma_q(df as f64 / 2.0, stat / 2.0);
    println!("chi2 {name}: chi2 = {stat:.1}, df = {df}, p = {p:.4}");
    assert!(
        p > SIGNIFICANCE,
        "{name}: chi2 = {stat:.1} with {df} dof, p = {p:.2e} < {SIGNIFICANCE}"
    );
    p
}

#[test]
fn chi2_gamma_q_matches_known_values() {
    // χ² with 10 dof: P(X > 18.307) = 0.05; with 1 dof: P(X > 3.841) = 0.05.
    assert!((gamma_q(5.0, 18.307 / 2.0) - 0.05).abs() < 1e-4);
    assert!((gamma_q(0.5, 3.841 / 2.0) - 0.05).abs() < 1e-4);
    assert!((gamma_q(50.0, 124.342 / 2.0) - 0.05).abs() < 1e-4); // 100 dof
}

#[test]
fn chi2_pathtrace_uniform_sphere() {
    chi2(
        "uniform sphere",
        200_000,
        |r| Some(sample_uniform_sphere(r.next_2d())),
        |_| pdf_uniform_sphere(),
    );
}

#[test]
fn chi2_pathtrace_cosine_hemisphere() {
    chi2(
        "cosine",
        200_000,
        |r| Some(sample_cosine_hemisphere(r.next_2d())),
        |d| pdf_cosine_hemisphere(d.z),
    );
}

#[test]
fn chi2_pathtrace_rejects_a_wrong_pdf() {
    // The test must be able to fail: cosine samples against the uniform hemisphere pdf.
    let r = std::panic::catch_unwind(|| {
        chi2(
            "cosine vs uniform",
            100_000,
            |r| Some(sample_cosine_hemisphere(r.next_2d())),
            |d| {
                if d.z > 0.0 {
                    1.0 / (2.0 * std::f32::consts::PI)
                } else {
                    0.0
                }
            },
        )
    });
    assert!(r.is_err(), "chi-square accepted a wrong density");
}

fn view_at(theta_deg: f32) -> Vec3 {
    let t = theta_deg.to_radians();
    Vec3::new(t.sin(), 0.0, t.cos())
}

#[test]
fn chi2_pathtrace_ggx_vndf_reflect() {
    for roughness in [0.3f32, 0.6, 1.0] {
        let alpha = roughness * roughness;
        for theta in [0.0f32, 45.0, 80.0] {
            let v = view_at(theta);
            chi2(
                &format!("ggx vndf r={roughness} θv={theta}"),
                300_000,
                |r| Some(sample_ggx_reflect(v, alpha, r.next_2d())).filter(|l| *l != Vec3::ZERO),
                |l| pdf_ggx_reflect(v, l, alpha),
            );
        }
    }
}

#[test]
fn chi2_pathtrace_ggx_vndf_normals() {
    // The microfacet normals themselves, against D_v(h).
    for (roughness, theta) in [(0.5f32, 30.0f32), (0.8, 70.0)] {
        let (alpha, v) = (roughness * roughness, view_at(theta));
        chi2(
            &format!("vndf normals r={roughness} θv={theta}"),
            300_000,
            |r| Some(sample_ggx_vndf(v, alpha, r.next_2d())),
            |h| pdf_ggx_vndf(v, h, alpha),
        );
    }
}

#[test]
fn chi2_pathtrace_brdf_mixture() {
    for (f0, diffuse, roughness, theta) in [
        (Vec3::splat(0.04), Vec3::new(0.8, 0.5, 0.2), 0.4f32, 60.0f32),
        (Vec3::splat(0.9), Vec3::ZERO, 0.7, 20.0),
    ] {
        let lobes = BrdfLobes::new(view_at(theta), roughness * roughness, f0, diffuse);
        chi2(
            &format!("brdf mixture p_spec={:.2}", lobes.p_spec),
            300_000,
            |r| {
                let u = r.next_f32();
                Some(sample_brdf(&lobes, u, r.next_2d())).filter(|l| *l != Vec3::ZERO)
            },
            |l| pdf_brdf(&lobes, l),
        );
    }
}

/// A 32×16 map: a dim gradient sky, a hot spot (a 2×2 "sun" 5000× brighter) and one black
/// row, rotated about +Y.
fn hot_spot_env() -> EnvMap {
    let (w, h) = (32usize, 16usize);
    let mut texels = vec![Vec3::ZERO; w * h];
    for j in 0..h {
        for i in 0..w {
            let g = 0.2 + 0.8 * (i as f32 / w as f32);
            texels[j * w + i] = if j == 12 {
                Vec3::ZERO
            } else {
                Vec3::new(g, 0.5 * g, 0.3)
            };
        }
    }
    for (i, j) in [(20, 4), (21, 4), (20, 5), (21, 5)] {
        texels[j * w + i] = Vec3::new(1000.0, 900.0, 800.0);
    }
    EnvMap {
        width: w,
        height: h,
        texels,
        rotation_y: 0.7,
    }
}

#[test]
fn chi2_pathtrace_env_distribution() {
    let env = hot_spot_env();
    let dist = EnvDistribution::new(&env).expect("non-black map");
    // Bin in world space with z up: swap y and z so the map's poles are off the bin poles.
    let to_bins = |d: Vec3| Vec3::new(d.x, d.z, d.y);
    chi2(
        "env map",
        400_000,
        |r| {
            dist.sample((r.next_f64(), r.next_f64()))
                .map(|(d, _)| to_bins(d))
        },
        |b| dist.pdf(Vec3::new(b.x, b.z, b.y)),
    );
    // The density sample() returns is the one pdf() gives for the same direction.
    let mut r = Rng::new(1, 2);
    for _ in 0..1000 {
        let (d, p) = dist.sample((r.next_f64(), r.next_f64())).unwrap();
        let q = dist.pdf(d);
        assert!(
            (p - q).abs() <= 1e-3 * p.max(q),
            "sample pdf {p} vs pdf() {q} at {d}"
        );
    }
}

#[test]
fn env_distribution_covers_every_lit_direction() {
    // Where the bilinear radiance is non-zero the density must be too (else MIS is biased
    // where only the environment strategy could find the light).
    let env = hot_spot_env();
    let dist = EnvDistribution::new(&env).unwrap();
    let mut r = Rng::new(9, 9);
    for _ in 0..20_000 {
        let d = sample_uniform_sphere(r.next_2d());
        if luminance(env.radiance(d)) > 0.0 && d.y.abs() < 0.999 {
            assert!(
                dist.pdf(d) > 0.0,
                "pdf 0 at {d} where radiance is {}",
                env.radiance(d)
            );
        }
    }
    assert!(EnvDistribution::new(&EnvMap::uniform(Vec3::ZERO)).is_none());
}

// ---------------------------------------------------------------------------------------
// BVH

/// Möller–Trumbore in f64: (t, b1, b2, smallest barycentric).
fn brute_hit(tri: &[Vec3; 3], o: Vec3, d: Vec3) -> Option<(f64, f64)> {
    let [a, b, c] = tri.map(|p| p.as_dvec3());
    let (o, d) = (o.as_dvec3(), d.as_dvec3());
    let (e1, e2) = (b - a, c - a);
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-300 {
        return None;
    }
    let s = o - a;
    let u = s.dot(p) / det;
    let q = s.cross(e1);
    let v = d.dot(q) / det;
    let t = e2.dot(q) / det;
    let margin = u.min(v).min(1.0 - u - v);
    if margin < 0.0 || t <= 0.0 {
        return None;
    }
    Some((t, margin))
}

#[test]
fn bvh_pathtrace_matches_brute_force_on_a_triangle_soup() {
    let mut r = Rng::new(42, 0);
    let v3 = |r: &mut Rng| Vec3::new(r.next_f32(), r.next_f32(), r.next_f32());
    let tris: Vec<[Vec3; 3]> = (0..3000)
        .map(|_| {
            let c = v3(&mut r) * 4.0 - 2.0;
            [
                c,
                c + (v3(&mut r) - 0.5) * 0.4,
                c + (v3(&mut r) - 0.5) * 0.4,
            ]
        })
        .collect();
    let bvh = Bvh::build(&tris);
    assert_eq!(bvh.triangle_count(), tris.len());
    let (mut hits, mut near_edge) = (0, 0);
    for _ in 0..3000 {
        let o = v3(&mut r) * 6.0 - 3.0;
        let d = (v3(&mut r) - 0.5).normalize();
        let got = bvh.intersect(o, d, 0.0, f32::INFINITY);
        let want = tris
            .iter()
            .enumerate()
            .filter_map(|(i, t)| brute_hit(t, o, d).map(|(t, m)| (t, m, i)))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        match (got, want) {
            (Some(g), Some((t, _, i))) => {
                hits += 1;
                assert!(
                    (g.t as f64 - t).abs() < 1e-4 * t.max(1.0),
                    "t {} vs {t}",
                    g.t
                );
                if g.prim as usize != i {
                    // Only acceptable if the two hits are at the same distance.
                    let other = brute_hit(&tris[g.prim as usize], o, d)
                        .expect("BVH hit must be a real hit");
                    assert!((other.0 - t).abs() < 1e-4, "prim {} vs {i}", g.prim);
                }
                let tri = tris[g.prim as usize];
                let p = tri[0] * (1.0 - g.b1 - g.b2) + tri[1] * g.b1 + tri[2] * g.b2;
                assert!(
                    (p - (o + d * g.t)).length() < 1e-4,
                    "barycentrics do not give the hit point"
                );
            }
            (None, None) => {}
            (g, Some((_, margin, _))) if g.is_none() && margin < 1e-5 => near_edge += 1,
            (Some(g), None) => {
                let (t, m) = brute_hit(&tris[g.prim as usize], o, d).unwrap_or((-1.0, -1.0));
                assert!(
                    m > -1e-5 && t > 0.0,
                    "BVH hit that brute force misses: {g:?}"
                );
                near_edge += 1;
            }
            (g, w) => panic!("BVH {g:?} vs brute force {w:?}"),
        }
        let tmax = 1.5f32;
        let want_occ = tris
            .iter()
            .any(|t| brute_hit(t, o, d).is_some_and(|(t, m)| t < tmax as f64 && m > 1e-5));
        if want_occ {
            assert!(bvh.occluded(o, d, 0.0, tmax), "occluded() missed a blocker");
        }
    }
    assert!(hits > 500, "test rays should mostly hit ({hits})");
    assert!(near_edge <= 3, "{near_edge} disagreements on edges");
}

/// The 8-ray traversal (`Bvh::intersect8_from`, the path tracer's camera rays) gives each
/// lane exactly the hit the one-ray traversal gives: same distance and barycentrics bit for
/// bit, the same triangle unless two hits lie at exactly the same distance. Rays include
/// the ones where the box test meets 0·∞ (a direction component exactly 0 with the origin
/// on a box plane), lanes past `n`, zero and NaN directions and per-lane `t_min`.
#[test]
fn bvh_pathtrace_eight_ray_traversal_equals_one_ray() {
    let mut r = Rng::new(7, 3);
    // Axis-aligned quads on an integer grid (box planes at exact values) and a random soup.
    let mut tris: Vec<[Vec3; 3]> = Vec::new();
    for i in -3..=3 {
        for j in -3..=3 {
            let (x, y) = (i as f32, j as f32);
            let z = ((i + j) % 3) as f32;
            tris.push([
                Vec3::new(x, y, z),
                Vec3::new(x + 1.0, y, z),
                Vec3::new(x, y + 1.0, z),
            ]);
            tris.push([
                Vec3::new(x + 1.0, y, z),
                Vec3::new(x + 1.0, y + 1.0, z),
                Vec3::new(x, y + 1.0, z),
            ]);
        }
    }
    let v3 = |r: &mut Rng| Vec3::new(r.next_f32(), r.next_f32(), r.next_f32());
    for _ in 0..2000 {
        let c = v3(&mut r) * 8.0 - 4.0;
        tris.push([
            c,
            c + (v3(&mut r) - 0.5) * 0.5,
            c + (v3(&mut r) - 0.5) * 0.5,
        ]);
    }
    let bvh = Bvh::build(&tris);
    let origins = [
        Vec3::new(0.0, 0.0, 9.0),
        Vec3::new(1.0, -2.0, 0.0),
        Vec3::new(0.3, 0.2, -7.5),
    ];
    let (mut lanes, mut hits, mut exact_axis) = (0, 0, 0);
    for (oi, &o) in origins.iter().enumerate() {
        for round in 0..150 {
            // Aimed into the scene: most lanes hit something.
            let base = ((v3(&mut r) * 6.0 - 3.0) - o).normalize();
            let dirs: [Vec3; 8] = std::array::from_fn(|i| {
                let mut d = (base + (v3(&mut r) - 0.5) * 0.2 * (round % 3) as f32).normalize();
                // Exactly axis-parallel components (∞ inverse) in some lanes.
                if (round + i) % 5 == 0 {
                    d.x = 0.0;
                }
                if (round + i) % 7 == 0 {
                    d.y = 0.0;
                }
                match (round + i) % 41 {
                    0 => Vec3::ZERO,
                    1 => Vec3::new(f32::NAN, 0.0, 1.0),
                    _ => d,
                }
            });
            let t_min: [f32; 8] = std::array::from_fn(|i| (i % 3) as f32 * 0.5);
            let n = if round % 4 == 0 { 5 } else { 8 };
            let got = bvh.intersect8_from(o, &dirs, &t_min, n, |p, _, _| p % 11 != 3 || oi == 0);
            for i in 0..8 {
                let want = if i < n {
                    bvh.intersect_with(o, dirs[i], t_min[i], f32::INFINITY, |p, _, _| {
                        p % 11 != 3 || oi == 0
                    })
                } else {
                    None
                };
                lanes += 1;
                exact_axis += usize::from(dirs[i].x == 0.0 || dirs[i].y == 0.0);
                match (got[i], want) {
                    (Some(g), Some(w)) => {
                        hits += 1;
                        assert_eq!(g.t.to_bits(), w.t.to_bits(), "lane {i}: {g:?} vs {w:?}");
                        if g.prim != w.prim {
                            assert_eq!(g.t, w.t);
                        } else {
                            assert_eq!(
                                (g.b1.to_bits(), g.b2.to_bits()),
                                (w.b1.to_bits(), w.b2.to_bits())
                            );
                        }
                    }
                    (g, w) => assert_eq!(g, w, "lane {i} of round {round}, origin {o}"),
                }
            }
        }
    }
    assert!(
        hits > lanes / 3,
        "the rays should mostly hit ({hits} of {lanes})"
    );
    assert!(
        exact_axis > 300,
        "axis-parallel rays must be exercised ({exact_axis})"
    );
}

#[test]
fn bvh_pathtrace_is_watertight_from_inside_a_closed_mesh() {
    let m = uv_sphere(1.0, 64, 32);
    let tris: Vec<[Vec3; 3]> = m
        .indices
        .iter()
        .map(|t| t.map(|i| m.positions[i as usize]))
        .collect();
    let bvh = Bvh::build(&tris);
    let mut r = Rng::new(7, 7);
    let mut misses = 0;
    for k in 0..100_000 {
        // Aim at vertices and edges too, where a non-watertight test leaks.
        let d = if k % 2 == 0 {
            sample_uniform_sphere(r.next_2d())
        } else {
            let t = tris[(r.next_u32() as usize) % tris.len()];
            let w = r.next_f32();
            (t[0] * w + t[1] * (1.0 - w)).normalize()
        };
        if bvh.intersect(Vec3::ZERO, d, 0.0, f32::INFINITY).is_none() {
            misses += 1;
        }
    }
    assert_eq!(misses, 0, "rays escaped a closed mesh");
}

#[test]
fn bvh_pathtrace_builds_200k_triangles_quickly() {
    let m = uv_sphere(1.0, 400, 250);
    let tris: Vec<[Vec3; 3]> = m
        .indices
        .iter()
        .map(|t| t.map(|i| m.positions[i as usize]))
        .collect();
    assert!(tris.len() > 190_000);
    let t0 = std::time::Instant::now();
    let bvh = Bvh::build(&tris);
    let secs = t0.elapsed().as_secs_f64();
    println!(
        "BVH: {} triangles, {} nodes, built in {:.3} s",
        tris.len(),
        bvh.node_count(),
        secs
    );
    // No assertion on time (machines are shared); correctness of a few rays instead.
    let mut r = Rng::new(3, 3);
    for _ in 0..1000 {
        let d = sample_uniform_sphere(r.next_2d());
        let h = bvh
            .intersect(d * 3.0, -d, 0.0, f32::INFINITY)
            .expect("ray at the sphere misses");
        assert!((h.t - 2.0).abs() < 1e-3, "t = {}", h.t);
    }
}

// ---------------------------------------------------------------------------------------
// renders

fn material(base: Vec3, metallic: f32, roughness: f32, reflectance: f32) -> Material {
    Material {
        name: "m".into(),
        base_color: base,
        metallic,
        roughness,
        reflectance,
        emissive: Vec3::ZERO,
        ..Default::default()
    }
}

fn scene(
    camera: Camera,
    w: u32,
    h: u32,
    env: Vec3,
    materials: Vec<Material>,
    meshes: Vec<Mesh>,
) -> Scene {
    Scene {
        name: "test".into(),
        base_dir: ".".into(),
        camera,
        image: ImageSettings {
            width: w,
            height: h,
            exposure: 0.0,
            tonemap: Tonemap::None,
            msaa: 1,
        },
        environment: Environment {
            source: EnvSource::Color(env),
            intensity: 1.0,
            rotation_y: 0.0,
            background: true,
            lighting: true,
        },
        materials,
        meshes,
        lights: Vec::new(),
        geometry: Default::default(),
        ibl_direction: Default::default(),
        shadows: false,
        occlusion: false,
        quality: Default::default(),
        background: Default::default(),
        textures: Default::default(),
        warnings: Vec::new(),
    }
}

fn cam(eye: Vec3, target: Vec3, fov_y: f32) -> Camera {
    Camera {
        eye,
        target,
        up: Vec3::Y,
        fov_y,
        near: 0.01,
    }
}

fn settings(w: u32, h: u32, spp: u32, visibility: bool) -> ReferenceSettings {
    ReferenceSettings {
        spp,
        noise: None,
        visibility,
        seed: 1234,
        threads: None,
        width: w,
        height: h,
        pixel_centres: false,
    }
}

/// ∫ f(l, v)(n·l) dl over the hemisphere by the midpoint rule in (θ, φ), n = +z, f64
/// oracle. 400×400 cells: converged to ~1e-5 for the roughness used here.
/// (`g`: the geometry term.)
fn albedo_g(p: &oracle::Params, v: DVec3, g: Geometry, ibl: bool) -> DVec3 {
    let (nt, np) = (400, 400);
    let (dt, dp) = (PI / 2.0 / nt as f64, 2.0 * PI / np as f64);
    let n = DVec3::Z;
    let mut s = DVec3::ZERO;
    for i in 0..nt {
        let th = (i as f64 + 0.5) * dt;
        let (st, ct) = th.sin_cos();
        for j in 0..np {
            let ph = (j as f64 + 0.5) * dp;
            let l = DVec3::new(st * ph.cos(), st * ph.sin(), ct);
            s += oracle::eval_cos_g(p, n, v, l, g, ibl) * st;
        }
    }
    s * dt * dp
}

fn oracle_params(m: &Material) -> oracle::Params {
    oracle::Params::new(
        m.base_color.as_dvec3(),
        m.metallic as f64,
        m.roughness as f64,
        m.reflectance as f64,
    )
}

/// A sphere (radius 1, finely tessellated) in a uniform environment, seen from z = 3.5.
fn furnace(env_l: Vec3, mat: Material) -> Scene {
    let mut s = scene(
        cam(Vec3::new(0.0, 0.0, 3.5), Vec3::ZERO, 40.0),
        48,
        32,
        env_l,
        vec![mat],
        vec![uv_sphere(1.0, 128, 64)],
    );
    s.meshes[0].transform = Mat4::IDENTITY;
    s
}

/// Pixels whose four corners all see the unit sphere, with their centre ray's (n, v) for an
/// analytic sphere, and n·v > 0.2 (away from the silhouette).
fn interior_pixels(s: &Scene, step: usize) -> Vec<(usize, DVec3, DVec3)> {
    let (w, h) = (s.image.width as usize, s.image.height as usize);
    let aspect = w as f32 / h as f32;
    let hit = |x: f32, y: f32| -> Option<(DVec3, DVec3)> {
        let d = s
            .camera
            .ray_dir(aspect, 2.0 * x / w as f32 - 1.0, 1.0 - 2.0 * y / h as f32)
            .as_dvec3();
        let o = s.camera.eye.as_dvec3();
        let b = o.dot(d);
        let disc = b * b - (o.length_squared() - 1.0);
        if disc <= 0.0 {
            return None;
        }
        let t = -b - disc.sqrt();
        let p = o + d * t;
        Some((p.normalize(), -d))
    };
    let mut out = Vec::new();
    for py in (0..h).step_by(step) {
        for px in (0..w).step_by(step) {
            let (x, y) = (px as f32, py as f32);
            if [(x, y), (x + 1.0, y), (x, y + 1.0), (x + 1.0, y + 1.0)]
                .iter()
                .all(|&(a, b)| hit(a, b).is_some())
            {
                let (n, v) = hit(x + 0.5, y + 0.5).unwrap();
                if n.dot(v) > 0.2 {
                    out.push((py * w + px, n, v));
                }
            }
        }
    }
    out
}

/// Expected radiance of a pixel lit by a uniform environment L: L · albedo(n, v), with v
/// brought into the frame where n = +z.
fn furnace_expected(m: &Material, l: Vec3, n: DVec3, v: DVec3) -> DVec3 {
    furnace_expected_g(m, l, n, v, Geometry::SchlickGgx)
}

/// [`furnace_expected`] with geometry term `g`.
fn furnace_expected_g(m: &Material, l: Vec3, n: DVec3, v: DVec3, g: Geometry) -> DVec3 {
    let (t, b) = n.any_orthonormal_pair();
    let v_local = DVec3::new(v.dot(t), v.dot(b), v.dot(n));
    albedo_g(&oracle_params(m), v_local, g, true) * l.as_dvec3()
}

fn check_against(img: &ReferenceImage, expected: &[(usize, DVec3)], rel: f64, what: &str) {
    let (mut diff_sum, mut var_sum) = (DVec3::ZERO, DVec3::ZERO);
    for &(i, want) in expected {
        let got = img.radiance[i].as_dvec3();
        let se = img.std_error[i].as_dvec3();
        for c in 0..3 {
            let tol = 4.0 * se[c] + rel * want[c] + 1e-6;
            assert!(
                (got[c] - want[c]).abs() <= tol,
                "{what}: pixel {i} channel {c}: {} vs expected {} (SE {})",
                got[c],
                want[c],
                se[c]
            );
        }
        diff_sum += got - want;
        var_sum += se * se;
    }
    // The mean over all checked pixels, far tighter than any one pixel.
    let k = expected.len() as f64;
    for c in 0..3 {
        let mean_want = expected.iter().map(|e| e.1[c]).sum::<f64>() / k;
        let tol = 4.0 * var_sum[c].sqrt() / k + rel * mean_want;
        assert!(
            (diff_sum[c] / k).abs() <= tol,
            "{what}: mean bias {} > {tol} in channel {c}",
            diff_sum[c] / k
        );
    }
}

#[test]
fn furnace_pathtrace_lambert_sphere_visibility_off_and_on() {
    // reflectance 0, metallic 0: Lambert plus the Schlick term that F0 = 0 still has at
    // grazing angles, (1 − l·h)⁵; the expected value is L · ∫ f cos from the f64 oracle.
    let mat = material(Vec3::new(0.8, 0.5, 0.25), 0.0, 0.6, 0.0);
    let l = Vec3::new(1.0, 0.9, 0.7);
    let s = furnace(l, mat.clone());
    let pix = interior_pixels(&s, 3);
    assert!(pix.len() > 40, "{} pixels", pix.len());
    let expected: Vec<(usize, DVec3)> = pix
        .iter()
        .map(|&(i, n, v)| (i, furnace_expected(&mat, l, n, v)))
        .collect();
    // The pixel value is an area average of a smooth function evaluated at the centre:
    // 0.3% covers the curvature across a pixel and the facets of the tessellated sphere.
    let off = render_reference(
        &s,
        &EnvMap::uniform(l),
        &settings(48, 32, 256, false),
        false,
    )
    .unwrap();
    check_against(&off, &expected, 3e-3, "furnace, visibility off");
    assert_eq!(off.rejected_samples, 0);
    // A lone convex sphere never occludes its own upper hemisphere, except for the
    // shading-normal terminator of a faceted mesh (directions above the interpolated normal
    // but below the facet): 1% more allowance for that.
    let on =
        render_reference(&s, &EnvMap::uniform(l), &settings(48, 32, 256, true), false).unwrap();
    check_against(&on, &expected, 1e-2, "furnace, visibility on");
    // Background where the sphere is missed: the environment itself.
    assert!((on.radiance[0] - l).length() < 1e-6);
}

#[test]
fn furnace_pathtrace_metal_through_the_map_distribution() {
    // A constant 16×8 map: the same light as a uniform one, but sampled through the 2D
    // piecewise-constant distribution (sin θ weighting, CDF inversion, rotation).
    let mat = material(Vec3::new(0.95, 0.64, 0.54), 1.0, 0.35, 0.5);
    let l = Vec3::splat(0.8);
    let env = EnvMap {
        width: 16,
        height: 8,
        texels: vec![l; 128],
        rotation_y: 1.1,
    };
    let mut s = furnace(l, mat.clone());
    let pix = interior_pixels(&s, 4);
    // Every geometry term: the tracer's environment integral uses the scene's.
    for g in Geometry::ALL {
        s.geometry = g;
        let expected: Vec<(usize, DVec3)> = pix
            .iter()
            .map(|&(i, n, v)| (i, furnace_expected_g(&mat, l, n, v, g)))
            .collect();
        let img = render_reference(&s, &env, &settings(48, 32, 128, false), false).unwrap();
        // The GGX lobe at roughness 0.35 changes faster across a pixel than Lambert: 0.5%.
        check_against(
            &img,
            &expected,
            5e-3,
            &format!("metal furnace, {}", g.name()),
        );
    }
}

#[test]
fn env_pathtrace_hot_spot_on_a_plane_matches_quadrature() {
    // A plane facing +Y under the hot-spot map, seen through a 1° camera, so every pixel
    // has (almost) the same view direction. Expected: ∫ L_env(l) f(l, v) (n·l) dl by the
    // midpoint rule over the map's own (u, v) parameterisation (dω = 2π² sin θ du dv),
    // sampling the same bilinear radiance the tracer sees.
    let env = hot_spot_env();
    let mat = material(Vec3::new(0.6, 0.6, 0.6), 0.0, 0.5, 0.5);
    let eye = Vec3::new(0.0, 2.0, 2.0);
    let mut s = scene(
        cam(eye, Vec3::ZERO, 1.0),
        16,
        16,
        Vec3::ONE,
        vec![mat.clone()],
        vec![plane(4.0, 4.0)],
    );
    s.environment.background = false;
    let img = render_reference(&s, &env, &settings(16, 16, 64, false), false).unwrap();
    let p = oracle_params(&mat);
    let v = (eye.as_dvec3()).normalize();
    let (nu, nv) = (2048, 1024);
    let mut want = DVec3::ZERO;
    for j in 0..nv {
        let vv = (j as f64 + 0.5) / nv as f64;
        let st = (vv * PI).sin();
        for i in 0..nu {
            let uu = (i as f64 + 0.5) / nu as f64;
            let d = env.to_world(uv_to_dir(uu as f32, vv as f32));
            let f = oracle::eval_cos(&p, DVec3::Y, v, d.as_dvec3(), true);
            if f != DVec3::ZERO {
                want += f * env.radiance(d).as_dvec3() * st;
            }
        }
    }
    want *= 2.0 * PI * PI / (nu * nv) as f64;
    let n = img.radiance.len() as f64;
    let mean: DVec3 = img.radiance.iter().map(|c| c.as_dvec3()).sum::<DVec3>() / n;
    let se: DVec3 = img
        .std_error
        .iter()
        .map(|c| (c * c).as_dvec3())
        .sum::<DVec3>()
        .map(f64::sqrt)
        / n;
    for c in 0..3 {
        // 0.5% for the quadrature of a 2×2-texel sun and the view changing across 1°.
        let tol = 4.0 * se[c] + 5e-3 * want[c];
        assert!(
            (mean[c] - want[c]).abs() <= tol,
            "channel {c}: {} vs {} (SE {})",
            mean[c],
            want[c],
            se[c]
        );
    }
    assert!(want.x > 1.0, "the hot spot should dominate: {want}");
}

/// The punctual lights of the closed-form test, written from the formulas in the brief
/// (not from `shade::lights`): irradiance and direction at p.
fn closed_form_lights(p: DVec3) -> Vec<(DVec3, DVec3)> {
    let sat = |x: f64| x.clamp(0.0, 1.0);
    let mut out = Vec::new();
    // point at (0.5, 1.5, 0.3), range 6, intensity (4, 3, 2)
    let to = DVec3::new(0.5, 1.5, 0.3) - p;
    let d2 = to.length_squared();
    let win = sat(1.0 - (d2.sqrt() / 6.0).powi(4)).powi(2);
    out.push((
        to.normalize(),
        DVec3::new(4.0, 3.0, 2.0) * win / d2.max(1e-4),
    ));
    // spot at (−1, 2, 0) along (0.2, −1, 0.1), inner 20°, outer 35°, no range, intensity 10
    let to = DVec3::new(-1.0, 2.0, 0.0) - p;
    let l = to.normalize();
    let axis = DVec3::new(0.2, -1.0, 0.1).normalize();
    let (ci, co) = (20f64.to_radians().cos(), 35f64.to_radians().cos());
    let t = sat(((-l).dot(axis) - co) / (ci - co));
    out.push((l, DVec3::splat(10.0) * t * t / to.length_squared()));
    // directional, travelling along (−0.3, −1, −0.2), illuminance 0.5
    out.push((-DVec3::new(-0.3, -1.0, -0.2).normalize(), DVec3::splat(0.5)));
    out
}

fn lit_plane_scene() -> Scene {
    let mat = material(Vec3::new(0.7, 0.5, 0.3), 0.3, 0.4, 0.5);
    let mut s = scene(
        cam(Vec3::new(0.0, 3.0, 3.0), Vec3::ZERO, 50.0),
        48,
        32,
        Vec3::ZERO,
        vec![mat],
        vec![plane(10.0, 10.0)],
    );
    s.environment.lighting = false;
    s.environment.background = false;
    let cos = |deg: f32| deg.to_radians().cos();
    s.lights = vec![
        Light {
            kind: LightKind::Point {
                position: Vec3::new(0.5, 1.5, 0.3),
                range: 6.0,
            },
            radiance: Vec3::new(4.0, 3.0, 2.0),
            cast_shadows: true,
            size: 0.0,
        },
        Light {
            kind: LightKind::Spot {
                position: Vec3::new(-1.0, 2.0, 0.0),
                direction: Vec3::new(0.2, -1.0, 0.1).normalize(),
                range: 0.0,
                cos_inner: cos(20.0),
                cos_outer: cos(35.0),
            },
            radiance: Vec3::splat(10.0),
            cast_shadows: true,
            size: 0.0,
        },
        Light {
            kind: LightKind::Directional {
                direction: Vec3::new(-0.3, -1.0, -0.2).normalize(),
            },
            radiance: Vec3::splat(0.5),
            cast_shadows: true,
            size: 0.0,
        },
    ];
    s
}

#[test]
fn lights_pathtrace_point_spot_directional_over_a_plane_match_the_closed_form() {
    let s = lit_plane_scene();
    let p = oracle_params(&s.materials[0]);
    let img = render_reference(
        &s,
        &EnvMap::uniform(Vec3::ZERO),
        &settings(48, 32, 64, true),
        false,
    )
    .unwrap();
    let (w, h) = (48usize, 32usize);
    let aspect = w as f32 / h as f32;
    let eye = s.camera.eye.as_dvec3();
    let mut checked = 0;
    for py in (1..h).step_by(5) {
        for px in (1..w).step_by(7) {
            // The pixel's area average of the closed form, 8×8 sub-pixel midpoints.
            let mut want = DVec3::ZERO;
            for a in 0..8 {
                for b in 0..8 {
                    let x = px as f32 + (a as f32 + 0.5) / 8.0;
                    let y = py as f32 + (b as f32 + 0.5) / 8.0;
                    let d = s
                        .camera
                        .ray_dir(aspect, 2.0 * x / w as f32 - 1.0, 1.0 - 2.0 * y / h as f32)
                        .as_dvec3();
                    assert!(d.y < 0.0);
                    let q = eye + d * (-eye.y / d.y);
                    for (l, e) in closed_form_lights(q) {
                        want += oracle::eval_cos(&p, DVec3::Y, -d, l, false) * e;
                    }
                }
            }
            want /= 64.0;
            let i = py * w + px;
            let got = img.radiance[i].as_dvec3();
            let se = img.std_error[i].as_dvec3();
            for c in 0..3 {
                // 0.1%: f32 against f64 and 8×8 midpoints against 64 jittered samples.
                let tol = 4.0 * se[c] + 1e-3 * want[c] + 1e-6;
                assert!(
                    (got[c] - want[c]).abs() <= tol,
                    "pixel ({px},{py}) c{c}: {} vs {}",
                    got[c],
                    want[c]
                );
            }
            checked += 1;
        }
    }
    assert!(checked >= 30);
}

#[test]
fn shadow_pathtrace_blocker_darkens_only_with_visibility() {
    let mut s = lit_plane_scene();
    s.lights = vec![Light {
        kind: LightKind::Point {
            position: Vec3::new(0.0, 2.0, 0.0),
            range: 0.0,
        },
        radiance: Vec3::splat(5.0),
        cast_shadows: true,
        size: 0.0,
    }];
    s.camera = cam(Vec3::new(0.0, 4.0, 2.0), Vec3::ZERO, 30.0);
    let mut blocker = uv_sphere(0.3, 32, 16);
    blocker.transform = Mat4::from_translation(Vec3::new(0.0, 1.0, 0.0));
    s.meshes.push(blocker);
    let env = EnvMap::uniform(Vec3::ZERO);
    let centre = 16 * 48 + 24;
    let on = render_reference(&s, &env, &settings(48, 32, 4, true), false).unwrap();
    let off = render_reference(&s, &env, &settings(48, 32, 4, false), false).unwrap();
    assert_eq!(
        on.radiance[centre],
        Vec3::ZERO,
        "the centre of the plane is in the blocker's shadow"
    );
    assert!(
        off.radiance[centre].x > 0.1,
        "without visibility the light reaches it: {}",
        off.radiance[centre]
    );
    // Outside the shadow both agree exactly (same samples, no occluder in the way).
    assert_eq!(on.radiance[2 * 48 + 2], off.radiance[2 * 48 + 2]);
}

#[test]
fn determinism_pathtrace_one_and_two_threads_agree() {
    let mut s = lit_plane_scene();
    s.environment.lighting = true;
    s.environment.background = true;
    let mut blocker = uv_sphere(0.5, 24, 12);
    blocker.transform = Mat4::from_translation(Vec3::new(0.0, 0.5, 0.0));
    s.meshes.push(blocker);
    s.materials.push(material(Vec3::splat(0.9), 1.0, 0.2, 0.5));
    s.meshes[1].material = 1;
    let env = hot_spot_env();
    let set = settings(40, 24, 8, true);
    let render = |n: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap();
        pool.install(|| render_reference(&s, &env, &set, false).unwrap())
    };
    let (a, b) = (render(1), render(2));
    assert_eq!(a.radiance, b.radiance);
    assert_eq!(a.std_error, b.std_error);
    let c = render_reference(
        &s,
        &env,
        &ReferenceSettings {
            threads: Some(2),
            ..set.clone()
        },
        false,
    )
    .unwrap();
    assert_eq!(a.radiance, c.radiance);
    let d = render_reference(&s, &env, &ReferenceSettings { seed: 99, ..set }, false).unwrap();
    assert_ne!(a.radiance, d.radiance, "the seed must matter");
}

#[test]
fn robustness_pathtrace_degenerate_input_stays_finite() {
    // Zero normals, a degenerate triangle, a light on the surface, roughness 0, an
    // extreme environment: no NaN, no Inf, no negative value.
    let mut m = plane(2.0, 2.0);
    m.normals = vec![Vec3::ZERO; 4];
    m.positions.push(Vec3::new(0.5, 0.5, 0.5));
    m.normals.push(Vec3::ZERO);
    m.indices.push([4, 4, 4]);
    let mat = material(Vec3::ONE, 1.0, 0.0, 1.0);
    let mut s = scene(
        cam(Vec3::new(0.0, 1.0, 1.0), Vec3::ZERO, 60.0),
        24,
        16,
        Vec3::ONE,
        vec![mat],
        vec![m],
    );
    s.lights = vec![Light {
        kind: LightKind::Point {
            position: Vec3::ZERO,
            range: 0.0,
        },
        radiance: Vec3::splat(1e3),
        cast_shadows: true,
        size: 0.0,
    }];
    let mut env = hot_spot_env();
    env.texels[5] = Vec3::splat(1e30);
    let img = render_reference(&s, &env, &settings(24, 16, 16, true), false).unwrap();
    assert!(
        img.radiance
            .iter()
            .all(|c| c.is_finite() && c.min_element() >= 0.0)
    );
    assert!(
        img.std_error
            .iter()
            .all(|c| c.is_finite() && c.min_element() >= 0.0)
    );
    assert!(render_reference(&s, &env, &settings(0, 16, 16, true), false).is_err());
    assert!(render_reference(&s, &env, &settings(24, 16, 0, true), false).is_err());
    let e = render_reference(
        &s,
        &env,
        &ReferenceSettings {
            threads: Some(0),
            ..settings(4, 4, 1, true)
        },
        false,
    )
    .unwrap_err()
    .to_string();
    assert!(!e.contains('\n') && e.contains("threads"), "{e}");
}

#[test]
fn output_pathtrace_run_reference_writes_exr_and_noise() {
    let dir = std::env::temp_dir().join(format!("specula-pt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("ref.exr");
    let s = lit_plane_scene();
    let img = run_reference(
        &s,
        &EnvMap::uniform(Vec3::ZERO),
        &settings(20, 12, 4, true),
        &out,
        false,
    )
    .unwrap();
    let (w, h, px, linear) = specula::internals::output::read_image(&out).unwrap();
    assert_eq!((w, h, linear), (20, 12, true));
    assert_eq!(px, img.radiance);
    let noise = std::fs::read_to_string(dir.join("ref.noise.json")).unwrap();
    assert!(
        noise.contains("\"spp\": 4")
            && noise.contains("\"visibility\": true")
            && noise.contains("mean_rel_std_error")
    );
    assert!(
        img.mean_rel_std_error > 0.0 && img.mean_rel_std_error < 1.0,
        "{}",
        img.mean_rel_std_error
    );
    // A bad output path is one line naming the file.
    let bad = dir.join("no-such-dir").join("x.exr");
    let e = run_reference(
        &s,
        &EnvMap::uniform(Vec3::ZERO),
        &settings(4, 4, 1, true),
        &bad,
        false,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("x.exr") && !e.contains('\n'), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn speed_pathtrace_spheres_scene_samples_per_second() {
    // The built-in 194k-triangle scene at a small size with a synthetic environment: prints
    // the numbers the report quotes; asserts only that the image is sane.
    let s = specula::internals::scene::load("spheres").unwrap();
    let env = hot_spot_env();
    let set = ReferenceSettings {
        spp: 4,
        noise: None,
        visibility: true,
        seed: 0,
        threads: None,
        width: 96,
        height: 54,
        pixel_centres: false,
    };
    let img = render_reference(&s, &env, &set, false).unwrap();
    println!(
        "spheres: {} triangles, BVH {:.3} s, {:.0} samples/s, mean rel SE {:.3}",
        s.triangle_count(),
        img.bvh_seconds,
        img.samples_per_sec,
        img.mean_rel_std_error
    );
    assert!(img.radiance.iter().all(|c| c.is_finite()));
    assert!(img.radiance.iter().any(|c| c.x > 0.0));
}

/// The scene of the determinism test: a lit plane under a glossy metal sphere.
fn glossy_blocker_scene() -> Scene {
    let mut s = lit_plane_scene();
    s.environment.lighting = true;
    s.environment.background = true;
    let mut blocker = uv_sphere(0.5, 24, 12);
    blocker.transform = Mat4::from_translation(Vec3::new(0.0, 0.5, 0.0));
    s.meshes.push(blocker);
    s.materials.push(material(Vec3::splat(0.9), 1.0, 0.2, 0.5));
    s.meshes[1].material = 1;
    s
}

#[test]
fn progressive_pathtrace_reaches_the_noise_target_deterministically() {
    let s = glossy_blocker_scene();
    let env = hot_spot_env();
    let set = ReferenceSettings {
        noise: Some(0.02),
        spp: 4096,
        ..settings(32, 20, 0, false)
    };
    let render = |n: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap();
        pool.install(|| render_reference(&s, &env, &set, false).unwrap())
    };
    let (a, b) = (render(1), render(2));
    assert_eq!(a.radiance, b.radiance, "1 and 2 threads");
    assert_eq!(a.spp, b.spp);
    assert!(a.mean_rel_std_error <= 0.02, "{}", a.mean_rel_std_error);
    assert_eq!(a.spp, a.passes * PASS_SPP);
    assert!(
        a.passes >= 4 && a.spp < 4096,
        "stopped at the target: {} spp",
        a.spp
    );
    assert!(a.noise_json().contains("\"noise_target\": 2e-2"));
    // The error estimate is honest: against an independent render (another seed, the same
    // passes: an unreachable target capped at the same spp), the per-pixel differences are
    // ~√2 × the estimated standard errors.
    let c = render_reference(
        &s,
        &env,
        &ReferenceSettings {
            seed: 7,
            noise: Some(1e-9),
            spp: a.spp,
            ..set.clone()
        },
        false,
    )
    .unwrap();
    let (mut z2, mut n) = (0.0f64, 0usize);
    for i in 0..a.radiance.len() {
        let se = a.std_error[i].y as f64;
        if se > 1e-6 {
            let d = (a.radiance[i].y - c.radiance[i].y) as f64;
            z2 += d * d / (2.0 * se * se);
            n += 1;
        }
    }
    let ratio = (z2 / n as f64).sqrt();
    eprintln!(
        "progressive: {} spp, noise {:.4}, difference / estimated error {ratio:.3}",
        a.spp, a.mean_rel_std_error
    );
    assert_eq!(c.spp, a.spp);
    // Measured 1.03 here (2000 spp, noise 0.0195); a wrong estimator (e.g. the spread of the pass means not divided
    // by the number of passes) is ≥ 3 off.
    assert!(
        (0.7..1.3).contains(&ratio),
        "difference / estimated error: {ratio}"
    );
    // Without a target the render is one pass of exactly `spp` samples.
    let fixed = render_reference(&s, &env, &settings(32, 20, 24, false), false).unwrap();
    assert_eq!((fixed.spp, fixed.passes), (24, 1));
    // A target outside (0, 1) is an error, not a hang.
    for bad in [0.0, -1.0, f64::NAN, 2.0] {
        let e = render_reference(
            &s,
            &env,
            &ReferenceSettings {
                noise: Some(bad),
                ..set.clone()
            },
            false,
        );
        assert!(e.is_err(), "noise {bad}");
    }
}
