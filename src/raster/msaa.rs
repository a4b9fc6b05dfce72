//! Multisampling: the sample positions, the per-pixel grouping of a tile's samples into
//! (pixel, triangle) shading pairs, and the resolve of shaded pairs into pixel radiance.
//!
//! Takes: the sample count (1, 4 or 8) and, after the visibility pass
//! ([`super::visibility::raster_tile_ms`]), the triangle id of every sample of a tile (plane
//! per sample, row stride [`TILE`]). Produces: per span of 8 pixels up to `S` *layers* — layer
//! k holds, per pixel, the k-th distinct triangle among its samples (first-seen order, so
//! layer 0 is sample 0's triangle), its coverage in samples, and the sample it was first
//! seen at; and [`resolve8`], the coverage-weighted mean of the layers' radiance in linear
//! radiance (before exposure and tone map, which `resolve.rs` applies afterwards).
//!
//! Shading runs once per (pixel, triangle) pair, never per sample: a span whose pixels each
//! hold one triangle has one layer and is shaded exactly as without multisampling; an edge
//! pixel adds one more layer entry per extra triangle (the background — no triangle — counts
//! as one, shaded once per pixel). Layer 0 is shaded as a whole 8-pixel span with the
//! shader's span entry point; the pairs of the other layers are packed, across spans, into
//! full 8-lane calls with per-lane pixel positions (`shade::tile::shade_tile_ms`). Shading
//! every layer as a span (lanes without an entry computed and dropped) was the first
//! version: 1.65 shaded lanes per pair against 1.06 at 1× (docs/msaa.md).
//!
//! By default ([`group_span_merged`]) the pairs of one pixel whose triangles are one smooth
//! surface (same material, a common vertex, continuous depth: `shade::tile::same_surface`)
//! are folded into one, so a pixel on an interior edge of a mesh shades once; silhouettes,
//! creases and material boundaries keep a pair per triangle. Measured on `spheres` 1080p:
//! 1.61 → 1.03 shades per visible pixel, 4×/1× instructions 2.15× → 1.87× (docs/msaa.md).
//!
//! Sample positions are the D3D11 / Vulkan standard patterns, in 1/16 pixel from the pixel
//! centre, y down (Vulkan's `standardSampleLocations`, the same lavapipe uses).

pub use super::tile::MAX_SAMPLES;
use super::tile::{TILE, TILE_PIXELS};
use crate::scene::NO_TRIANGLE;
use crate::simd::{F8, V3x8};

/// Standard 4× pattern (1/16 px from the centre, y down).
pub const STANDARD_4: [(i32, i32); 4] = [(-2, -6), (6, -2), (-6, 2), (2, 6)];
/// Standard 8× pattern (1/16 px from the centre, y down).
pub const STANDARD_8: [(i32, i32); 8] = [
    (1, -3),
    (-1, 3),
    (5, 1),
    (-3, -5),
    (-5, 5),
    (-7, -1),
    (3, 7),
    (7, -7),
];
/// One sample, at the centre.
pub const CENTRE: [(i32, i32); 1] = [(0, 0)];

/// The sample positions for `samples` per pixel (1, 4 or 8; anything else is refused by
/// [`check`] before a frame is rendered, and reads as 1 here).
pub fn positions(samples: u32) -> &'static [(i32, i32)] {
    match samples {
        4 => &STANDARD_4,
        8 => &STANDARD_8,
        _ => &CENTRE,
    }
}

/// The one-line error for a sample count other than 1, 4 or 8.
pub fn check(samples: u32) -> Result<u32, String> {
    match samples {
        1 | 4 | 8 => Ok(samples),
        n => Err(format!("msaa = {n} must be 1, 4 or 8")),
    }
}

/// The shading pairs of one span of 8 pixels: `layers` layers, each with a triangle id per
/// lane ([`NO_TRIANGLE`] for the background), the sample it was first seen at (its depth
/// and centre depth are read there) and its coverage in samples (0: no entry in this layer).
/// `merged`: pairs folded into another pair of their pixel ([`group_span_merged`]).
pub struct SpanPairs {
    pub layers: usize,
    pub ids: [[u32; 8]; MAX_SAMPLES],
    pub first: [[u8; 8]; MAX_SAMPLES],
    pub count: [[u8; 8]; MAX_SAMPLES],
    pub merged: u32,
}

/// Group the samples of the span at tile offset `off` (8 pixels, row stride [`TILE`]) into
/// pairs, one per distinct triangle of each pixel (the exact per-triangle mode). `ids`
/// holds `samples` planes of [`TILE_PIXELS`] ids each.
#[inline(always)]
pub fn group_span(ids: &[u32], samples: usize, off: usize) -> SpanPairs {
    group_span_merged(ids, &[], samples, off, |_, _, _, _| false)
}

/// [`group_span`], then, per pixel, each pair that `same(a, b, za, zb)` calls the same
/// surface as an earlier kept pair of the pixel (triangles a and b, their depths at the
/// pixel centre, read from the centre-depth planes `zc` at each pair's first sample) is
/// folded into it: one pair, coverage summed, shaded with the earlier pair's triangle (so
/// layer 0 is still sample 0's) at the pixel centre, its attributes extrapolated where the
/// centre lies outside it. Pixels where every sample holds
/// one surface thus shade once, as without multisampling; true silhouettes and material
/// boundaries keep one pair per triangle. The background never merges. An empty `zc`:
/// no merging (`same` is not called).
#[inline(always)]
pub fn group_span_merged(
    ids: &[u32],
    zc: &[f32],
    samples: usize,
    off: usize,
    mut same: impl FnMut(u32, u32, f32, f32) -> bool,
) -> SpanPairs {
    let mut p = SpanPairs {
        layers: 1,
        ids: [[NO_TRIANGLE; 8]; MAX_SAMPLES],
        first: [[0; 8]; MAX_SAMPLES],
        count: [[0; 8]; MAX_SAMPLES],
        merged: 0,
    };
    // Fast path: every sample plane equals sample 0's over the span (the span's pixels each
    // hold one triangle): one layer with full coverage, no per-sample search.
    let plane0 = &ids[off..off + 8];
    if (1..samples).all(|s| &ids[s * TILE_PIXELS + off..s * TILE_PIXELS + off + 8] == plane0) {
        p.ids[0].copy_from_slice(plane0);
        p.count[0] = [samples as u8; 8];
        return p;
    }
    // Fast path of the merge: every sample whose triangle differs from its pixel's sample 0
    // is on sample 0's surface. One layer again, as if each pixel held one triangle.
    let merge = !zc.is_empty();
    if let Some(merged) = merge
        .then(|| all_on_sample0(ids, zc, samples, off, &mut same))
        .flatten()
    {
        p.ids[0].copy_from_slice(plane0);
        p.count[0] = [samples as u8; 8];
        p.merged = merged;
        return p;
    }
    for lane in 0..8 {
        let mut id = [NO_TRIANGLE; MAX_SAMPLES];
        let mut first = [0u8; MAX_SAMPLES];
        let mut count = [0u8; MAX_SAMPLES];
        let mut n = 0usize;
        for s in 0..samples {
            let t = ids[s * TILE_PIXELS + off + lane];
            match id[..n].iter().position(|&k| k == t) {
                Some(k) => count[k] += 1,
                None => {
                    id[n] = t;
                    first[n] = s as u8;
                    count[n] = 1;
                    n += 1;
                }
            }
        }
        // Fold each pair into the earliest kept pair of the same surface (its triangle, seen
        // first, shades the group: layer 0's is still sample 0's).
        let mut kept = n;
        if merge && n > 1 {
            let z = |k: usize| zc[first[k] as usize * TILE_PIXELS + off + lane];
            let mut live = [true; MAX_SAMPLES];
            for k in 1..n {
                if id[k] == NO_TRIANGLE {
                    continue;
                }
                let zk = z(k);
                if let Some(j) = (0..k)
                    .find(|&j| live[j] && id[j] != NO_TRIANGLE && same(id[j], id[k], z(j), zk))
                {
                    count[j] += count[k];
                    live[k] = false;
                    kept -= 1;
                }
            }
            if kept < n {
                let mut m = 0;
                for j in 0..n {
                    if live[j] {
                        (id[m], first[m], count[m]) = (id[j], first[j], count[j]);
                        m += 1;
                    }
                }
                p.merged += (n - kept) as u32;
            }
        }
        for k in 0..kept {
            p.ids[k][lane] = id[k];
            p.first[k][lane] = first[k];
            p.count[k][lane] = count[k];
        }
        p.layers = p.layers.max(kept);
    }
    p
}

/// Whether, in every pixel of the span at `off`, each sample's triangle is sample 0's or
/// `same` as it (neither the background); then the number of pairs that merging folds away
/// (distinct other triangles per pixel), else `None`.
#[inline]
fn all_on_sample0(
    ids: &[u32],
    zc: &[f32],
    samples: usize,
    off: usize,
    same: &mut impl FnMut(u32, u32, f32, f32) -> bool,
) -> Option<u32> {
    let mut merged = 0;
    for lane in 0..8 {
        let a = ids[off + lane];
        let mut others = [NO_TRIANGLE; MAX_SAMPLES];
        let mut n = 0;
        for s in 1..samples {
            let o = s * TILE_PIXELS + off + lane;
            let b = ids[o];
            if b == a || others[..n].contains(&b) {
                continue;
            }
            if a == NO_TRIANGLE || b == NO_TRIANGLE || !same(a, b, zc[off + lane], zc[o]) {
                return None;
            }
            others[n] = b;
            n += 1;
        }
        merged += n as u32;
    }
    Some(merged)
}

/// The resolve of one layer into a span's radiance: `acc + c · count / samples` per lane
/// (layer 0 starts from zero). A pixel whose samples all hold one triangle gets
/// `c · 1.0`, i.e. exactly the single-sample shader's value.
#[inline(always)]
pub fn resolve8(acc: Option<V3x8>, c: V3x8, count: [u8; 8], samples: usize) -> V3x8 {
    let w = F8::from(count.map(|n| n as f32 / samples as f32));
    let c = V3x8::new(c.x * w, c.y * w, c.z * w);
    match acc {
        None => c,
        Some(a) => a + c,
    }
}

/// Scalar twin of [`resolve8`] for one pixel: Σ_k c_k · count_k / samples, in layer order.
pub fn resolve(layers: &[(glam::Vec3, u8)], samples: usize) -> glam::Vec3 {
    let mut acc = glam::Vec3::ZERO;
    for (k, &(c, n)) in layers.iter().enumerate() {
        let w = n as f32 / samples as f32;
        let c = glam::Vec3::new(c.x * w, c.y * w, c.z * w);
        acc = if k == 0 { c } else { acc + c };
    }
    acc
}

/// Offset of pixel (x, y) of a tile in a sample plane (row stride [`TILE`]).
#[inline(always)]
pub fn plane_offset(x: u32, y: u32) -> usize {
    (y * TILE + x) as usize
}
