//! Shadow lookups: how much of a light reaches 8 shaded points, from its shadow map.
//!
//! Takes: a [`ShadowMap`], 8 world points with their unit normals and directions to the
//! light, the span's pixel position (it picks the kernel rotation) and the light's
//! [`Soft`]ness. Produces: a visibility in [0, 1] per lane that multiplies the light's
//! contribution.
//!
//! ```text
//! bias:    p' = p + n · texel(d) · NORMAL_OFFSET · sin θ          (normal offset)
//!          depth test  d(p') − texel(d) · (CONST + SLOPE · min(tan θ, 10)) ≤ stored
//! PCF:     16 taps of a Poisson disk, radius PCF_RADIUS texels, rotated per pixel by a
//!          4×4 pattern of 16 angles (no per-pixel sin/cos), nearest texel per tap;
//!          the first RING (8, the disk's rim) first: all pass → 1, all fail → 0, else
//!          the other 8 too and lit/16
//! PCSS:    8 taps (every other one) of blocker search over the light's footprint; penumbra
//!          point/spot w = radius · (d − d_blocker) / d_blocker,
//!          directional w = tan(½ angular diameter) · (d − d_blocker),
//!          then PCF with radius max(PCF_RADIUS, w / texel), at most MAX_FILTER texels
//! ```
//!
//! Early-outs (exact: they skip only taps whose outcome they know): a hard light's
//! lookup reads the nearest and farthest depth of the 5×5 texels its taps can
//! touch ([`ShadowMap::window`]); all lanes lit or shadowed there → 1 or 0 without taps.
//! A soft light's lookup takes one rectangle for its 8 lanes' blocker-search footprints
//! and reads the (nearest, farthest) depth of the at most 2×2 blocks of its min/max
//! pyramid that hold it ([`ShadowMap::depth_range`], four scalar reads): lit when the
//! nearest is not before a lane's receiver, shadowed when the farthest over the search
//! and the widest PCF footprint the blockers allow is before it ([`span_early_out`]).
//! Measured on `shadows` 1080p (callgrind): lookups 364.6 M → 314.3 M for 8.2 M more in
//! the maps (the pyramids); the alternative, the per-lane test on fixed 32×32 blocks (the
//! scalar twin's) kept after the span test, cost 29 M more per frame (docs/shadows.md).
//!
//! θ is the angle between the normal and the light. A lane outside the map, or behind a
//! perspective light, is lit. [`visibility`] is the scalar twin of [`visibility8`] (the
//! test oracle: the same operations per lane).

use super::map::{COARSE, Projection, ShadowMap};
use crate::simd::{F8, V3x8, gather_with, gather8_clamped, select, splat, to_u32_lanes};
use glam::{Vec2, Vec3, Vec4Swizzles};

/// Normal offset, in texels at the receiver, scaled by sin θ.
pub const NORMAL_OFFSET: f32 = 1.5;
/// Constant depth bias, in texels at the receiver.
pub const CONST_BIAS: f32 = 0.5;
/// Slope-scaled depth bias, in texels per unit of tan θ.
pub const SLOPE_BIAS: f32 = 1.0;
/// Radius of the hard-shadow PCF kernel, texels.
pub const PCF_RADIUS: f32 = 1.5;
/// Largest PCF / blocker-search radius, texels.
pub const MAX_FILTER: f32 = 24.0;
/// The longest [`POISSON`] tap, rounded up (1.2339: the taps are not all in the unit
/// disk): a kernel of radius r reaches r × this along u or v (tests/shadows.rs checks
/// every rotated tap).
pub const TAP_REACH: f32 = 1.2345;
/// How far a hard light's taps reach from the lookup point along u or v, texels:
/// [`PCF_RADIUS`] × [`TAP_REACH`] = 1.852, rounded up, and below 2, so the taps of one
/// lookup lie in a [`WINDOW`](super::map::WINDOW)² block of texels.
pub const HARD_REACH: f32 = 1.86;

/// Poisson-disk taps in the unit disk (the 16 of Fernando 2005's PCSS sample), ordered
/// so that the first [`RING`] are the first ring of the PCF filter — eight outer taps
/// (|p| ≥ 0.81) no more than 61° apart around the disk, chosen by exhaustive search over
/// the 8-subsets for the smallest largest angular gap — and the even ones are the blocker
/// search's (the same eight taps as before the reordering: 4 of them in the ring).
pub const POISSON: [[f32; 2]; 16] = [
    [-0.942_016_2, -0.399_062_2],
    [0.945_586_1, -0.768_907_3],
    [-0.094_184_1, -0.929_388_7],
    [0.974_844, 0.756_483_8],
    [-0.915_885_8, 0.457_714_3],
    [0.791_975_1, 0.190_901_9],
    [0.199_841_3, 0.786_413_7],
    [-0.814_099_6, 0.914_375_9],
    [-0.382_775_4, 0.276_768_5],
    [0.344_959_4, 0.293_877_6],
    [0.443_233_2, -0.975_115_5],
    [-0.815_442_3, -0.879_124_6],
    [-0.264_969_1, -0.418_930_2],
    [0.537_429_8, -0.473_734_2],
    [-0.241_888_4, 0.997_065_1],
    [0.143_831_6, -0.141_007_9],
];

/// Taps of the PCF filter's first ring (the first of [`POISSON`]): where a lane's ring taps
/// all pass or all fail, its visibility is 1 or 0 without the other taps.
pub const RING: usize = 8;

/// How soft a light's shadow is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Soft {
    /// A point-like emitter: PCF only.
    Hard,
    /// A sphere of this radius (point and spot lights).
    Radius(f32),
    /// A distant disk: tan of half its angular diameter (directional lights).
    Angle(f32),
}

/// The kernel rotations of a 4×4 pixel block: (cos, sin) of (k + ½)·2π/16 with k in 4×4
/// Bayer order, so neighbouring pixels get far-apart angles (no per-pixel sin/cos: those
/// cost more than the 16 taps).
pub const ROTATIONS: [[f32; 2]; 16] = [
    [0.98078525, 0.19509032],
    [-0.98078525, -0.19509032],
    [0.55557024, 0.8314696],
    [-0.55557024, -0.8314696],
    [0.19509032, -0.98078525],
    [-0.19509032, 0.98078525],
    [0.8314696, -0.55557024],
    [-0.8314696, 0.55557024],
    [0.19509032, 0.98078525],
    [-0.19509032, -0.98078525],
    [0.8314696, 0.55557024],
    [-0.8314696, -0.55557024],
    [0.98078525, -0.19509032],
    [-0.98078525, 0.19509032],
    [0.55557024, -0.8314696],
    [-0.55557024, 0.8314696],
];

/// The kernel rotation of pixel (x, y).
#[inline(always)]
fn rotation(x: u32, y: u32) -> (f32, f32) {
    let [c, s] = ROTATIONS[((y & 3) * 4 + (x & 3)) as usize];
    (c, s)
}

/// The rotated unit kernel of every span phase: `KERNEL[(x & 3) | (y & 3) << 2][k]` holds,
/// per lane i of a span starting at pixel (x, y), tap k's offset (u, v) rotated by
/// [`rotation`]`(x + i, y)` — `px·c − py·s` and `px·s + py·c`, the same operations in the
/// same order as the scalar twin, evaluated at compile time (IEEE arithmetic, so the
/// same bits). A tap then costs one multiply per axis instead of three operations.
static KERNEL: [[[[f32; 8]; 2]; 16]; 16] = kernel_table();

const fn kernel_table() -> [[[[f32; 8]; 2]; 16]; 16] {
    let mut t = [[[[0.0f32; 8]; 2]; 16]; 16];
    let mut phase = 0;
    while phase < 16 {
        let (x, y) = (phase & 3, phase >> 2);
        let mut k = 0;
        while k < 16 {
            let [px, py] = POISSON[k];
            let mut i = 0;
            while i < 8 {
                let [c, s] = ROTATIONS[(y & 3) * 4 + ((x + i) & 3)];
                t[phase][k][0][i] = px * c - py * s;
                t[phase][k][1][i] = px * s + py * c;
                i += 1;
            }
            k += 1;
        }
        phase += 1;
    }
    t
}

/// Scalar twin of [`visibility8`] for one point seen at pixel (x, y).
pub fn visibility(map: &ShadowMap, soft: Soft, p: Vec3, n: Vec3, l: Vec3, x: u32, y: u32) -> f32 {
    scalar(map, soft, p, n, l, (x, y), true)
}

/// [`visibility`] without the first-ring shortcut: all 16 PCF taps always (the test
/// oracle of the shortcut, and what the filter was before it).
pub fn visibility_full_kernel(
    map: &ShadowMap,
    soft: Soft,
    p: Vec3,
    n: Vec3,
    l: Vec3,
    x: u32,
    y: u32,
) -> f32 {
    scalar(map, soft, p, n, l, (x, y), false)
}

fn scalar(
    map: &ShadowMap,
    soft: Soft,
    p: Vec3,
    n: Vec3,
    l: Vec3,
    (x, y): (u32, u32),
    ring: bool,
) -> f32 {
    let nl = n.dot(l).clamp(0.0, 1.0);
    let sin = (1.0 - nl * nl).max(0.0).sqrt();
    let d0 = (p - map.origin).dot(map.axis);
    let tw = map.texel_at(d0.max(1e-6));
    let q = p + n * (tw * NORMAL_OFFSET * sin);
    let c = map.view_proj * q.extend(1.0);
    let inv_w = 1.0 / c.w;
    let size = map.size as f32;
    let u = (c.x * inv_w * 0.5 + 0.5) * size;
    let v = (0.5 - c.y * inv_w * 0.5) * size;
    let d = (q - map.origin).dot(map.axis);
    let behind = match map.projection {
        Projection::Ortho { near, .. } => (d - near).max(0.0),
        Projection::Perspective { .. } => d,
    };
    let tan = (sin / nl.max(1e-3)).min(10.0);
    let dr = d - tw * (CONST_BIAS + SLOPE_BIAS * tan);
    let persp = matches!(map.projection, Projection::Perspective { .. });
    let inside = u >= 0.0 && u < size && v >= 0.0 && v < size && (!persp || c.w > 0.0);
    if !inside {
        return 1.0;
    }
    // The kernel's radius times the longest tap: how far a tap can land.
    let reach = TAP_REACH
        * match soft {
            Soft::Hard => PCF_RADIUS,
            Soft::Radius(r) => (r / tw).clamp(PCF_RADIUS, MAX_FILTER),
            Soft::Angle(t) => (t * behind / tw).clamp(PCF_RADIUS, MAX_FILTER),
        };
    if reach < COARSE as f32 * 0.5 {
        let nc = map.size / COARSE;
        let b = |s: f32| ((s.floor().clamp(0.0, size - 1.0)) as u32 / COARSE).min(nc - 1);
        let zmin = [
            (u - reach, v - reach),
            (u + reach, v - reach),
            (u - reach, v + reach),
            (u + reach, v + reach),
        ]
        .iter()
        .map(|&(a, c)| map.coarse[(b(c) * nc + b(a)) as usize])
        .fold(f32::INFINITY, f32::min);
        if zmin >= dr {
            return 1.0;
        }
    }
    let (rc, rs) = rotation(x, y);
    let tap = |k: usize, r: f32| -> f32 {
        let [px, py] = POISSON[k];
        let o = Vec2::new(px * rc - py * rs, px * rs + py * rc) * r;
        let tx = (u + o.x).floor().clamp(0.0, size - 1.0) as u32;
        let ty = (v + o.y).floor().clamp(0.0, size - 1.0) as u32;
        map.texel_depth(tx, ty)
    };
    let radius = match soft {
        Soft::Hard => PCF_RADIUS,
        _ => {
            let search = match soft {
                Soft::Radius(r) => r,
                Soft::Angle(t) => t * behind,
                Soft::Hard => 0.0,
            };
            let rs_tex = (search / tw).clamp(PCF_RADIUS, MAX_FILTER);
            let (mut sum, mut count) = (0.0f32, 0.0f32);
            for k in (0..16).step_by(2) {
                let z = tap(k, rs_tex);
                if z < dr {
                    sum += z;
                    count += 1.0;
                }
            }
            if count == 0.0 {
                return 1.0;
            }
            let db = (sum / count).max(1e-6);
            let w = match soft {
                Soft::Radius(r) => r * (dr - db) / db,
                Soft::Angle(t) => t * (dr - db),
                Soft::Hard => 0.0,
            };
            (w / tw).clamp(PCF_RADIUS, MAX_FILTER)
        }
    };
    let mut lit = 0.0f32;
    for k in 0..RING {
        if tap(k, radius) >= dr {
            lit += 1.0;
        }
    }
    if ring && (lit == 0.0 || lit == RING as f32) {
        return lit * (1.0 / RING as f32);
    }
    for k in RING..16 {
        if tap(k, radius) >= dr {
            lit += 1.0;
        }
    }
    lit * (1.0 / 16.0)
}

/// The depths of 8 taps at texel coordinates `tx`, `ty` (floats holding integers in
/// [0, size − 1], clamped by the caller), row-major: offset `ty·size + tx`, exact in f32
/// (below 2048² < 2²⁴), so a plain truncation (`fast_trunc_int`: no NaN or negative
/// lane to fix up) gives the index.
#[inline(always)]
fn tap_depth8(map: &ShadowMap, tx: F8, ty: F8) -> F8 {
    let at = ty.mul_add(splat(map.size as f32), tx);
    gather8_clamped(&map.depth, bytemuck::cast(at.fast_trunc_int()))
}

/// The light's visibility at 8 points (see the module doc); `x, y` is the span's first pixel.
pub fn visibility8(map: &ShadowMap, soft: Soft, p: V3x8, n: V3x8, l: V3x8, x: u32, y: u32) -> F8 {
    visibility8_with(map, soft, p, n, l, x, y, true)
}

/// [`visibility8`] with the soft lights' per-span early-out on or off (off: every
/// undecided lane filters; the test oracle of the early-out, which must give the same
/// bits).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn visibility8_with(
    map: &ShadowMap,
    soft: Soft,
    p: V3x8,
    n: V3x8,
    l: V3x8,
    x: u32,
    y: u32,
    span_test: bool,
) -> F8 {
    // `fast_max` / `fast_min` throughout: `wide`'s `max` / `min` test their right operand
    // for NaN and blend (LLVM keeps the test even for a constant: two more instructions
    // per use, ~20% of a span's set-up); every right operand here is a constant or the
    // map's last texel coordinate, never NaN, and then `vmaxps` / `vminps` alone give
    // the same bits (a NaN left operand yields the right one either way).
    let nl = n.dot(l).fast_max(F8::ZERO).fast_min(F8::ONE);
    let sin = (F8::ONE - nl * nl).fast_max(F8::ZERO).sqrt();
    let axis = V3x8::splat(map.axis);
    let origin = V3x8::splat(map.origin);
    let d0 = (p - origin).dot(axis);
    let tw = match map.projection {
        Projection::Ortho { .. } => splat(map.texel),
        Projection::Perspective { .. } => splat(map.texel) * d0.fast_max(splat(1e-6)),
    };
    let q = n.mul_add(tw * splat(NORMAL_OFFSET) * sin, p);
    let m = map.view_proj;
    let row = |r: glam::Vec4| {
        splat(r.x).mul_add(
            q.x,
            splat(r.y).mul_add(q.y, splat(r.z).mul_add(q.z, splat(r.w))),
        )
    };
    let (cx, cy, cw) = (row(m.row(0)), row(m.row(1)), row(m.row(3)));
    let inv_w = F8::ONE / cw;
    let size = map.size as f32;
    let half = splat(0.5);
    let u = (cx * inv_w).mul_add(half, half) * splat(size);
    let v = (half - cy * inv_w * half) * splat(size);
    let d = (q - origin).dot(axis);
    // How far the receiver is behind the map's near plane (what a directional light's
    // penumbra grows with).
    let behind = match map.projection {
        Projection::Ortho { near, .. } => (d - splat(near)).fast_max(F8::ZERO),
        Projection::Perspective { .. } => d,
    };
    let tan = (sin / nl.fast_max(splat(1e-3))).fast_min(splat(10.0));
    let dr = d - tw * splat(SLOPE_BIAS).mul_add(tan, splat(CONST_BIAS));
    let persp = matches!(map.projection, Projection::Perspective { .. });
    let mut inside = u.simd_ge(F8::ZERO) & u.simd_lt(splat(size)) & v.simd_ge(F8::ZERO);
    inside &= v.simd_lt(splat(size));
    if persp {
        inside &= cw.simd_gt(F8::ZERO);
    }
    if inside.to_bitmask() == 0 {
        return F8::ONE;
    }
    // Outside lanes read texel 0 (finite) and are replaced by 1 at the end.
    let u = select(inside, u, F8::ZERO);
    let v = select(inside, v, F8::ZERO);
    let hi = splat(size - 1.0);
    // Lit everywhere the kernel can reach (the blocker search's or PCF's footprint): no
    // blocker in front of the receiver in any coarse block the footprint touches. Exact:
    // the taps it skips would all have passed.
    // (The kernel's radius times the longest tap: how far a tap can land.)
    let reach = splat(TAP_REACH)
        * match soft {
            Soft::Hard => splat(PCF_RADIUS),
            Soft::Radius(r) => (splat(r) / tw)
                .fast_max(splat(PCF_RADIUS))
                .fast_min(splat(MAX_FILTER)),
            Soft::Angle(t) => (splat(t) * behind / tw)
                .fast_max(splat(PCF_RADIUS))
                .fast_min(splat(MAX_FILTER)),
        };
    if soft == Soft::Hard && !map.window.is_empty() {
        // Hard light: every tap lies in the WINDOW² texels from floor(u − HARD_REACH) (both
        // clamped to the map as the taps are): their nearest depth not before the receiver
        // means every tap passes (1), their farthest before it that none does (0). Exact.
        let corner = |s: F8| {
            (s - splat(HARD_REACH))
                .floor()
                .fast_max(F8::ZERO)
                .fast_min(hi)
        };
        let idx = to_u32_lanes(corner(v).mul_add(splat(size), corner(u)));
        let [near, far] = gather_with(&map.window, idx, |w| *w);
        let (all_lit, all_dark) = (near.simd_ge(dr), far.simd_lt(dr));
        if (all_lit | all_dark | !inside).to_bitmask() == 0xFF {
            return select(all_dark & inside, F8::ZERO, F8::ONE);
        }
    } else if span_test && let Some(vis) = span_early_out(map, soft, (u, v, dr, tw), reach, inside)
    {
        // A soft light's map: the per-span test on its min/max pyramid. It replaced the
        // per-lane test on the 32×32 coarse blocks (which the scalar twin keeps): keeping
        // both cost 29 M instructions more on `shadows` 1080p than the span test alone.
        return vis;
    }
    let kernel = &KERNEL[((x & 3) | (y & 3) << 2) as usize];
    let tap = |k: usize, r: F8| -> F8 {
        let [kx, ky] = kernel[k];
        let ox = F8::from(kx) * r;
        let oy = F8::from(ky) * r;
        let tx = (u + ox).floor().fast_max(F8::ZERO).fast_min(hi);
        let ty = (v + oy).floor().fast_max(F8::ZERO).fast_min(hi);
        tap_depth8(map, tx, ty)
    };
    let mut lit_always = F8::ZERO;
    let radius = match soft {
        Soft::Hard => splat(PCF_RADIUS),
        _ => {
            let search = match soft {
                Soft::Radius(r) => splat(r),
                Soft::Angle(t) => splat(t) * behind,
                Soft::Hard => F8::ZERO,
            };
            let rs_tex = (search / tw)
                .fast_max(splat(PCF_RADIUS))
                .fast_min(splat(MAX_FILTER));
            let (mut sum, mut count) = (F8::ZERO, F8::ZERO);
            for k in (0..16).step_by(2) {
                let z = tap(k, rs_tex);
                let b = z.simd_lt(dr);
                sum += select(b, z, F8::ZERO);
                count += select(b, F8::ONE, F8::ZERO);
            }
            let none = count.simd_eq(F8::ZERO);
            if (none | !inside).to_bitmask() == 0xFF {
                return F8::ONE;
            }
            lit_always = none;
            let db = (sum / count.fast_max(F8::ONE)).fast_max(splat(1e-6));
            let w = match soft {
                Soft::Radius(r) => splat(r) * (dr - db) / db,
                Soft::Angle(t) => splat(t) * (dr - db),
                Soft::Hard => F8::ZERO,
            };
            (w / tw)
                .fast_max(splat(PCF_RADIUS))
                .fast_min(splat(MAX_FILTER))
        }
    };
    // The first ring; a lane whose ring taps agree is 0 or 1 without the others.
    let mut ring = F8::ZERO;
    for k in 0..RING {
        ring += select(tap(k, radius).simd_ge(dr), F8::ONE, F8::ZERO);
    }
    let agree = ring.simd_eq(F8::ZERO) | ring.simd_eq(splat(RING as f32));
    let ring_vis = ring * splat(1.0 / RING as f32);
    let counted = inside & !lit_always;
    if (agree | !counted).to_bitmask() == 0xFF {
        return select(counted, ring_vis, F8::ONE);
    }
    let mut lit = ring;
    for k in RING..16 {
        lit += select(tap(k, radius).simd_ge(dr), F8::ONE, F8::ZERO);
    }
    let vis = select(agree, ring_vis, lit * splat(1.0 / 16.0));
    select(counted, vis, F8::ONE)
}

/// The texel rectangle (x0, y0, x1, y1) every tap of reach `r` texels from the lanes
/// `m` of (u, v) can read (clamped to the map as the taps are); `None` for no lane.
/// The four folds over the lanes are one [`min_lanes4`] (the maxima as minima of the
/// negated sums, exact); floor and clamp are monotone, so taking them after the fold
/// gives what taking them per lane would.
#[inline(always)]
fn span_rect(size: u32, u: F8, v: F8, r: F8, m: F8) -> Option<(u32, u32, u32, u32)> {
    if m.to_bitmask() == 0 {
        return None;
    }
    let inf = splat(f32::INFINITY);
    let [u0, v0, nu1, nv1] = min_lanes4(
        select(m, u - r, inf),
        select(m, v - r, inf),
        select(m, -(u + r), inf),
        select(m, -(v + r), inf),
    );
    let top = (size - 1) as f32;
    let c = |s: f32| s.floor().clamp(0.0, top) as u32;
    Some((c(u0), c(v0), c(-nu1), c(-nv1)))
}

/// The smallest lane of each of four vectors, for lanes that are never NaN (the
/// rectangle's coordinates: finite, or +∞ for a masked lane) — plain compares, so the
/// same value as a fold with `f32::min`, whose NaN rule made the folds cost ~100
/// instructions per span (42.8 M on `shadows` 1080p). With AVX: two lane-half permutes,
/// one shuffle and one in-lane permute reduce all four together.
#[inline(always)]
fn min_lanes4(a: F8, b: F8, c: F8, d: F8) -> [f32; 4] {
    #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
    {
        use safe_arch::*;
        let m = |x: F8| -> m256 { bytemuck::cast(x) };
        let (a, b, c, d) = (m(a), m(b), m(c), m(d));
        // Low half: the minima of a's two halves, high half: b's (and c's, d's).
        let x = min_m256(permute2z_m256::<0x20>(a, b), permute2z_m256::<0x31>(a, b));
        let y = min_m256(permute2z_m256::<0x20>(c, d), permute2z_m256::<0x31>(c, d));
        // Per half: [x0 x1 y0 y1] against [x2 x3 y2 y3], then the pairs swapped.
        let z = min_m256(shuffle_m256::<0x44>(x, y), shuffle_m256::<0xEE>(x, y));
        let w: [f32; 8] = bytemuck::cast(min_m256(z, permute_m256::<0xB1>(z)));
        [w[0], w[4], w[2], w[6]]
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx")))]
    {
        let fold = |x: F8| {
            let t = x.to_array();
            t.into_iter().fold(t[0], |a, b| if b < a { b } else { a })
        };
        [fold(a), fold(b), fold(c), fold(d)]
    }
}

/// The per-span early-out of a soft light (PCSS), from the min/max pyramid
/// ([`ShadowMap::depth_range`]), exact (it decides a lane only when every tap's outcome
/// is known). One rectangle for the 8 lanes' blocker-search footprints (`reach`, texels):
/// nearest depth not before a lane's receiver → no blocker, 1; farthest depth before it
/// → all 8 search taps are blockers, so the mean blocker depth is at least that
/// rectangle's nearest and the PCF radius at most the one it gives (the penumbra width
/// decreases with the blocker depth); if the farthest depth over that PCF footprint is
/// before the receiver too (the search footprint's, when the PCF one fits inside it),
/// every PCF tap fails: 0. `Some` when every inside lane is decided.
#[inline(always)]
fn span_early_out(
    map: &ShadowMap,
    soft: Soft,
    (u, v, dr, tw): (F8, F8, F8, F8),
    reach: F8,
    inside: F8,
) -> Option<F8> {
    let (x0, y0, x1, y1) = span_rect(map.size, u, v, reach, inside)?;
    let [zmin, zmax] = map.depth_range(x0, y0, x1, y1)?;
    let lit = splat(zmin).simd_ge(dr);
    let mut dark = splat(zmax).simd_lt(dr) & inside;
    if (lit | dark | !inside).to_bitmask() != 0xFF {
        return None;
    }
    if dark.to_bitmask() != 0 {
        // Mean blocker depth ≥ zmin (less a margin for the rounding of the 8-term sum:
        // relative 7·2⁻²⁴ at most).
        let db = splat((zmin * (1.0 - 1e-5)).max(1e-6));
        let w = match soft {
            Soft::Radius(r) => splat(r) * (dr - db) / db,
            Soft::Angle(t) => splat(t) * (dr - db),
            Soft::Hard => F8::ZERO,
        };
        let radius = (w / tw)
            .fast_max(splat(PCF_RADIUS))
            .fast_min(splat(MAX_FILTER));
        let pcf = splat(TAP_REACH) * radius;
        let wider = dark & pcf.simd_gt(reach);
        if let Some((a, b, c, d)) = span_rect(map.size, u, v, pcf, wider) {
            let [_, zmax2] = map.depth_range(a, b, c, d)?;
            dark &= !wider | splat(zmax2).simd_lt(dr);
            if (lit | dark | !inside).to_bitmask() != 0xFF {
                return None;
            }
        }
    }
    Some(select(dark, F8::ZERO, F8::ONE))
}

/// Whether a soft light's lookup at any point of the world box `lo..hi` (with any unit
/// normal, any pixel) returns 1 because its blocker search finds no blocker — then the
/// caller may skip the lookups of every point in the box (the same bits: [`visibility8`]
/// returns exactly 1 there). Conservative (`false` when unsure: a hard light, no
/// pyramid, a box reaching behind a perspective light). The box is grown by the largest
/// normal offset; its corners' projections bound every offset point's (u, v) (a convex
/// box in front of the light projects into the hull of its corners' images), grown by the
/// widest blocker search over the box plus a texel for rounding; no texel of the pyramid
/// blocks covering that rectangle may lie before the box's farthest depth (with a margin
/// for rounding), which bounds every lane's biased receiver depth from above.
pub fn box_lit(map: &ShadowMap, soft: Soft, lo: Vec3, hi: Vec3) -> bool {
    if soft == Soft::Hard || map.mip.is_empty() || !(lo.is_finite() && hi.is_finite()) {
        return false;
    }
    let corners = |lo: Vec3, hi: Vec3| {
        (0..8).map(move |i| {
            Vec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            )
        })
    };
    let depth = |p: Vec3| (p - map.origin).dot(map.axis);
    let (d0_lo, d0_hi) = corners(lo, hi).fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), p| {
        let d = depth(p);
        (a.min(d), b.max(d))
    });
    let persp = matches!(map.projection, Projection::Perspective { .. });
    // The largest texel at a receiver, and the largest normal offset (1.01: unit normals
    // up to rounding, and the texel's own rounding).
    let tw_hi = map.texel_at(d0_hi.max(1e-6));
    let grow = Vec3::splat(tw_hi * NORMAL_OFFSET * 1.01);
    let (elo, ehi) = (lo - grow, hi + grow);
    let size = map.size as f32;
    let (mut u0, mut u1, mut v0, mut v1) = (
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::INFINITY,
        f32::NEG_INFINITY,
    );
    let mut d_hi = f32::NEG_INFINITY;
    for q in corners(elo, ehi) {
        let c = map.view_proj * q.extend(1.0);
        if persp && c.w <= 1e-6 {
            return false;
        }
        let u = (c.x / c.w * 0.5 + 0.5) * size;
        let v = (0.5 - c.y / c.w * 0.5) * size;
        (u0, u1, v0, v1) = (u0.min(u), u1.max(u), v0.min(v), v1.max(v));
        d_hi = d_hi.max(depth(q));
    }
    // The widest blocker search over the box, texels (the lookup's rs_tex, bounded).
    let search = match soft {
        Soft::Radius(r) => r / map.texel_at(d0_lo.max(1e-6)),
        Soft::Angle(t) => {
            let near = match map.projection {
                Projection::Ortho { near, .. } => near,
                Projection::Perspective { .. } => 0.0,
            };
            t * (d_hi - near).max(0.0) / map.texel_at(d0_lo.max(1e-6))
        }
        Soft::Hard => PCF_RADIUS,
    };
    let reach = TAP_REACH * search.clamp(PCF_RADIUS, MAX_FILTER) * 1.001 + 1.0;
    if !(u0.is_finite() && u1.is_finite() && v0.is_finite() && v1.is_finite() && reach.is_finite())
    {
        return false;
    }
    let top = size - 1.0;
    let c = |s: f32| s.floor().clamp(0.0, top) as u32;
    let Some([zmin, _]) =
        map.depth_range(c(u0 - reach), c(v0 - reach), c(u1 + reach), c(v1 + reach))
    else {
        return false;
    };
    zmin >= d_hi + d_hi.abs() * 1e-4 + 1e-6
}

/// The world → texel projection of a point (for tests): (u, v, depth).
pub fn project(map: &ShadowMap, p: Vec3) -> Vec3 {
    let c = map.view_proj * p.extend(1.0);
    let ndc = c.xy() / c.w;
    let size = map.size as f32;
    Vec3::new(
        (ndc.x * 0.5 + 0.5) * size,
        (0.5 - ndc.y * 0.5) * size,
        (p - map.origin).dot(map.axis),
    )
}
