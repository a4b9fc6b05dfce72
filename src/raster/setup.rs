//! Triangle setup: snap to fixed point, cull, and build edge functions, the depth plane and
//! the shading record.
//!
//! Takes: clip-space triangles (after [`super::clip`]). Produces: [`RasterTri`]s — edge
//! functions in 8-bit sub-pixel fixed point (i64, exact), a screen-space bounding box and
//! an f32 depth plane — and one [`ShadeTri`] per visible source triangle holding what the
//! shader needs to reconstruct perspective-correct barycentrics at any pixel.
//!
//! Conventions: screen y points down, pixel (px, py) has its centre at (px + ½, py + ½);
//! front faces are counter-clockwise in NDC (y up), i.e. clockwise on screen; back faces
//! and zero-area triangles are culled here. Fill rule: top-left — a pixel centre exactly on
//! an edge belongs to the triangle only if that edge is a top edge (horizontal, interior
//! below) or a left edge (interior to its right), so two triangles sharing an edge cover
//! each pixel exactly once. The rule is folded into the edge constant as a bias of 1 (all
//! values are integers), so the rasterizer's test is just `E > 0`.
//!
//! Why fixed point: snapped vertex positions make shared edges bit-identical between the
//! triangles that share them, and edge functions exact; f32 edge functions leak pixels at
//! shared edges. Coordinates are bounded by the guard band (±2^15 px → 24 bits), so edge
//! values fit in 50 bits of i64 with no overflow, whatever the input.

use glam::{DMat3, DVec3, Vec3, Vec4};

/// Sub-pixel precision in bits (as in D3D11 and llvmpipe).
pub const SUBPIXEL_BITS: u32 = 8;
/// One pixel in fixed-point units.
pub const ONE: i64 = 1 << SUBPIXEL_BITS;

/// A (sub-)triangle ready for the rasterizer.
#[derive(Clone, Copy, Debug)]
pub struct RasterTri {
    /// Edge k at the centre of pixel (px, py) is `e0[k] + dx[k]·px + dy[k]·py`; the pixel is
    /// inside when all three are > 0 (the top-left bias is included in `e0`).
    pub e0: [i64; 3],
    pub dx: [i64; 3],
    pub dy: [i64; 3],
    /// Pixel bounding box, clipped to the viewport: x0..x1, y0..y1 (exclusive ends).
    pub bbox: [u32; 4],
    /// Depth (z/w, reversed: 1 at the near plane, → 0 far) at the centre of the bounding
    /// box's first pixel (x0, y0), and its steps per pixel in x and y. Referenced there, not
    /// at the screen origin, so that f32 evaluation never extrapolates far.
    pub z0: f32,
    pub zx: f32,
    pub zy: f32,
    /// Index of the source triangle (its [`ShadeTri`] slot).
    pub id: u32,
    /// Its material is alpha-masked: coverage also needs the alpha test, and a block it
    /// covers is not known to be hidden behind it (no hierarchical-depth update).
    pub masked: bool,
}

/// Everything the shader needs about a source triangle, independent of clipping.
#[derive(Clone, Copy, Debug, Default)]
pub struct ShadeTri {
    /// Perspective-correct barycentrics at pixel centre (sx, sy): u = M·(sx, sy, 1),
    /// b = u / (u0 + u1 + u2). Rows of M.
    pub m: [Vec3; 3],
    /// World-space vertex normals.
    pub n: [Vec3; 3],
    /// Material index.
    pub material: u32,
}

/// True when the triangle with clip-space vertices `c` is front-facing (counter-clockwise
/// in NDC, y up). The sign of det[(x, y, w) columns] is the orientation of the projected
/// triangle, also for triangles that cross the near plane (no division by w).
pub fn is_front_facing(c: [Vec4; 3]) -> bool {
    let col = |v: Vec4| DVec3::new(v.x as f64, v.y as f64, v.w as f64);
    DMat3::from_cols(col(c[0]), col(c[1]), col(c[2])).determinant() > 0.0
}

/// Snap a clip-space vertex to fixed-point screen coordinates and depth.
#[inline]
pub fn snap(v: Vec4, w: u32, h: u32) -> (i64, i64, f32) {
    let inv_w = 1.0 / v.w;
    let sx = (v.x * inv_w + 1.0) * 0.5 * w as f32;
    let sy = (1.0 - v.y * inv_w) * 0.5 * h as f32;
    // Clipping keeps |sx|, |sy| ≤ 2^15; the clamp (to 2^16) only guards the edge-function
    // arithmetic against overflow should rounding ever let a vertex past the guard band.
    let lim = 2.0 * crate::raster::clip::GUARD_PX * ONE as f32;
    let fx = |s: f32| {
        if s.is_nan() {
            0
        } else {
            (s * ONE as f32).round().clamp(-lim, lim) as i64
        }
    };
    (fx(sx), fx(sy), v.z * inv_w)
}

/// Result of setting up one screen triangle.
pub enum Setup {
    Tri(RasterTri),
    BackFace,
    ZeroArea,
    /// No pixel centre is inside: the bounding box is empty after clipping to the viewport,
    /// or (not multisampled) a small box holds no centre inside the edges.
    Empty,
}

/// Set up a triangle from snapped vertices (fixed-point x, y and depth).
pub fn setup(v: [(i64, i64, f32); 3], width: u32, height: u32, id: u32, cull_back: bool) -> Setup {
    setup_ms(v, width, height, id, cull_back, false)
}

/// [`setup`] for a multisampled frame when `ms`: the bounding box then holds every pixel
/// with a point within ½ px of its centre in the triangle's box (sample offsets are below
/// ½ px), not only the pixels whose centre can be inside.
#[inline]
pub fn setup_ms(
    v: [(i64, i64, f32); 3],
    width: u32,
    height: u32,
    id: u32,
    cull_back: bool,
    ms: bool,
) -> Setup {
    let [a, mut b, mut c] = v;
    let area = (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0);
    if area == 0 {
        return Setup::ZeroArea;
    }
    // Edge functions below are positive inside when `area` > 0. A front face
    // (counter-clockwise in NDC, y up) has `area` < 0 on the y-down screen: swap two
    // vertices to make its interior positive.
    if area > 0 {
        if cull_back {
            return Setup::BackFace;
        }
    } else {
        std::mem::swap(&mut b, &mut c);
    }
    let (mut e0, mut dx, mut dy) = ([0i64; 3], [0i64; 3], [0i64; 3]);
    for (k, (p, q)) in [(a, b), (b, c), (c, a)].into_iter().enumerate() {
        // E(x, y) = A·x + B·y + C, positive inside.
        let ea = -(q.1 - p.1);
        let eb = q.0 - p.0;
        let ec = -(ea * p.0 + eb * p.1);
        let top_left = ea > 0 || (ea == 0 && eb > 0);
        // At the centre of pixel (0, 0): x = y = ONE/2.
        e0[k] = ea * (ONE / 2) + eb * (ONE / 2) + ec + top_left as i64;
        dx[k] = ea * ONE;
        dy[k] = eb * ONE;
    }
    let xmin = a.0.min(b.0).min(c.0);
    let xmax = a.0.max(b.0).max(c.0);
    let ymin = a.1.min(b.1).min(c.1);
    let ymax = a.1.max(b.1).max(c.1);
    // Pixel px can be covered only if its centre px·ONE + ONE/2 lies in [min, max].
    // Multisampled: a sample at ≤ ½ px from the centre, so widen by ½ px each way.
    let r = if ms { ONE / 2 } else { 0 };
    let lo = |m: i64| ((m - r - ONE / 2 + ONE - 1).div_euclid(ONE)).max(0);
    let hi = |m: i64, lim: u32| ((m + r - ONE / 2).div_euclid(ONE) + 1).min(lim as i64);
    let (x0, x1, y0, y1) = (lo(xmin), hi(xmax, width), lo(ymin), hi(ymax, height));
    if x0 >= x1 || y0 >= y1 {
        return Setup::Empty;
    }
    // A small triangle that contains none of its box's pixel centres covers nothing: drop
    // it here, before its depth plane, shading record, bin entry and raster visit. At 10⁶
    // triangles on a 1080p frame most triangles are this small (see docs/performance.md,
    // "Front end"). Multisampled frames test samples, not centres: not culled here.
    if !ms
        && x1 - x0 <= SMALL_BOX
        && y1 - y0 <= SMALL_BOX
        && !covers_a_centre(&e0, &dx, &dy, [x0, x1, y0, y1])
    {
        return Setup::Empty;
    }
    // Depth plane through the snapped vertices, in pixel units.
    let f = |p: (i64, i64, f32)| (p.0 as f64 / ONE as f64, p.1 as f64 / ONE as f64, p.2 as f64);
    let (pa, pb, pc) = (f(a), f(b), f(c));
    let (ux, uy, uz) = (pb.0 - pa.0, pb.1 - pa.1, pb.2 - pa.2);
    let (vx, vy, vz) = (pc.0 - pa.0, pc.1 - pa.1, pc.2 - pa.2);
    let det = ux * vy - uy * vx;
    let zx = (uz * vy - uy * vz) / det;
    let zy = (ux * vz - uz * vx) / det;
    let z0 = pa.2 + zx * (x0 as f64 + 0.5 - pa.0) + zy * (y0 as f64 + 0.5 - pa.1);
    Setup::Tri(RasterTri {
        e0,
        dx,
        dy,
        bbox: [x0 as u32, x1 as u32, y0 as u32, y1 as u32],
        z0: z0 as f32,
        zx: zx as f32,
        zy: zy as f32,
        id,
        masked: false,
    })
}

/// Boxes up to this many pixels wide and high are tested pixel centre by pixel centre in
/// [`setup_ms`] ([`covers_a_centre`]).
pub const SMALL_BOX: i64 = 4;

/// True when some pixel centre of the box `[x0, x1, y0, y1]` (exclusive ends) is inside the
/// edge functions — the rasterizer's own test (`E > 0` for all three edges, top-left bias
/// in `e0`), so `false` means the rasterizer would cover no pixel of the triangle.
#[inline]
pub fn covers_a_centre(e0: &[i64; 3], dx: &[i64; 3], dy: &[i64; 3], b: [i64; 4]) -> bool {
    for py in b[2]..b[3] {
        for px in b[0]..b[1] {
            if (0..3).all(|k| e0[k] + dx[k] * px + dy[k] * py > 0) {
                return true;
            }
        }
    }
    false
}

/// Twice the signed screen area of snapped vertices (y down): 0 for a zero-area triangle,
/// > 0 for a back face (see [`setup_ms`]). The front end's first test of a triangle.
#[inline]
pub fn signed_area(v: &[(i64, i64, f32); 3]) -> i64 {
    let [a, b, c] = v;
    (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0)
}

/// The (x, y, w) columns of a triangle's clip-space vertices in f64 and their determinant.
fn clip_columns(c: [Vec4; 3]) -> (DMat3, f64) {
    let col = |v: Vec4| DVec3::new(v.x as f64, v.y as f64, v.w as f64);
    let cm = DMat3::from_cols(col(c[0]), col(c[1]), col(c[2]));
    let det = cm.determinant();
    (cm, det)
}

/// Exactly when [`barycentric_matrix`] returns `None` for *finite* clip-space vertices, at
/// a fraction of its cost (the depth-only front end of the shadow maps needs the verdict,
/// not the matrix): the determinant is 0. Why nothing else can fail: products of three
/// finite f32 stay below 10¹¹⁶ in f64, so the determinant is finite; every term of it is
/// a multiple of 2⁻⁴⁴⁷ (f32 values are multiples of 2⁻¹⁴⁹), so when it is not 0 it is at
/// least ~10⁻¹³⁵ in magnitude, the inverse's entries (cofactors below 10⁷⁸ over it) and
/// the scaled rows stay finite, and an invertible matrix's inverse is not all zeros.
pub fn plane_through_eye(c: [Vec4; 3]) -> bool {
    let (_, det) = clip_columns(c);
    !det.is_finite() || det == 0.0
}

/// The barycentric reconstruction matrix for a source triangle with clip-space vertices
/// `c` (works for triangles that cross the near plane: it never divides by w). Returns
/// `None` when the triangle's plane passes through the eye (it has no screen area).
pub fn barycentric_matrix(c: [Vec4; 3], width: u32, height: u32) -> Option<[Vec3; 3]> {
    // Columns (x_i, y_i, w_i): a point with barycentrics b has 2D-homogeneous clip coords
    // C·b, so b ∝ C⁻¹·(x_ndc, y_ndc, 1); then fold in screen → NDC.
    let (cm, det) = clip_columns(c);
    if !det.is_finite() || det == 0.0 {
        return None;
    }
    let to_ndc = DMat3::from_cols(
        DVec3::new(2.0 / width as f64, 0.0, 0.0),
        DVec3::new(0.0, -2.0 / height as f64, 0.0),
        DVec3::new(-1.0, 1.0, 1.0),
    );
    let m = cm.inverse() * to_ndc;
    // The overall scale cancels in b = u / Σu: normalise it to keep f32 in range.
    let rows = [m.row(0), m.row(1), m.row(2)];
    let s = rows
        .iter()
        .map(|r| r.abs().max_element())
        .fold(0.0, f64::max);
    if !(s.is_finite() && s > 0.0) {
        return None;
    }
    Some(rows.map(|r| (r / s).as_vec3()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn barycentrics_reproduce_vertices() {
        let c = [
            Vec4::new(-0.5, -0.5, 0.1, 1.0),
            Vec4::new(0.5, -0.4, 0.1, 2.0),
            Vec4::new(0.0, 0.6, 0.1, 4.0),
        ];
        let m = barycentric_matrix(c, 200, 100).unwrap();
        for (i, v) in c.iter().enumerate() {
            let sx = (v.x / v.w + 1.0) * 100.0;
            let sy = (1.0 - v.y / v.w) * 50.0;
            let u = Vec3::new(
                m[0].dot(Vec3::new(sx, sy, 1.0)),
                m[1].dot(Vec3::new(sx, sy, 1.0)),
                m[2].dot(Vec3::new(sx, sy, 1.0)),
            );
            let b = u / (u.x + u.y + u.z);
            assert!((b[i] - 1.0).abs() < 1e-5, "vertex {i}: {b:?}");
        }
    }

    #[test]
    fn facing_agrees_with_setup() {
        // Counter-clockwise in NDC: front; setup culls the reversed order as a back face.
        let c = [
            Vec4::new(-0.5, -0.5, 0.1, 1.0),
            Vec4::new(0.5, -0.4, 0.1, 2.0),
            Vec4::new(0.0, 0.6, 0.1, 4.0),
        ];
        assert!(is_front_facing(c));
        assert!(!is_front_facing([c[0], c[2], c[1]]));
        let s = c.map(|v| snap(v, 200, 100));
        assert!(matches!(setup(s, 200, 100, 0, true), Setup::Tri(_)));
        assert!(matches!(
            setup([s[0], s[2], s[1]], 200, 100, 0, true),
            Setup::BackFace
        ));
    }
}
