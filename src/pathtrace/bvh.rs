//! A bounding volume hierarchy over world-space triangles, for the path tracer's rays.
//!
//! Takes: a list of triangles (three world positions each). Produces: a flat array of
//! 32-byte nodes in depth-first order (an interior node's left child follows it directly,
//! the right child is at `offset`), the triangles re-ordered so every leaf is one contiguous
//! run, and two queries: the closest hit ([`Bvh::intersect`]) and any hit
//! ([`Bvh::occluded`], for shadow rays).
//!
//! Camera rays share an origin and are coherent, so [`Bvh::intersect8_from`] takes 8 of
//! them down the tree together: one 8-lane box test per node, the scalar watertight triangle
//! test per ray that reached a leaf. Measured (callgrind, `specula reference spheres
//! --visibility off --spp 2` at 640×360, one thread): 3 548 → 2 687 instructions per sample
//! (traversal 1 790 → 1 065 per camera ray; with the camera basis computed once per pass),
//! the same EXR bytes on `spheres`, `suzanne`, `textured`, `shadows`.
//!
//! Build: top-down binned SAH (16 bins along the largest centroid extent, Wald 2007), leaves
//! of at most 4 triangles unless splitting costs more; a degenerate split (all centroids in
//! one bin) falls back to a median split, and past depth 48 every split is a median split,
//! which bounds the depth and so the traversal stack. O(n log n): 2·10⁵ triangles build in
//! well under a second on one core.
//!
//! Ray/triangle: the watertight test of Woop, Benthin and Wald (JCGT 2013): the ray is
//! sheared to +z and the edge functions are evaluated in 2D, so a ray through a shared edge or
//! vertex hits at least one of the triangles meeting there. Box tests scale the far distance
//! by 1 + 2γ₃ (pbrt's conservative slab test) so that rounding never culls a hit triangle.

use crate::simd::{F8, mask_bits, max_num8, min_num8, select, splat};
use glam::Vec3;

const BINS: usize = 16;
const MAX_LEAF: usize = 4;
const MEDIAN_DEPTH: u32 = 48;
/// Traversal stack size; depth is bounded by MEDIAN_DEPTH + log2(n).
const STACK: usize = 96;

#[derive(Clone, Copy, Debug)]
#[repr(C)]
struct Node {
    min: Vec3,
    /// Leaf: index of the first triangle; interior: index of the right child.
    offset: u32,
    max: Vec3,
    /// Leaf: number of triangles (≥ 1); interior: 0.
    count: u16,
    /// Interior: the split axis (0, 1, 2), used to visit the nearer child first.
    axis: u16,
}

impl Node {
    /// An interior node's children (node `idx`'s) as (nearer, farther) for a ray whose
    /// direction is negative along the split axis (`neg`) or not.
    #[inline]
    fn children(&self, idx: usize, neg: bool) -> (usize, usize) {
        if neg {
            (self.offset as usize, idx + 1)
        } else {
            (idx + 1, self.offset as usize)
        }
    }
}

// Two nodes per 64-byte cache line: traversal reads one node per step, and the layout
// (two Vec3 bounds, a u32 and two u16) must not grow by accident.
const _: () = assert!(std::mem::size_of::<Node>() == 32);
const _: () = assert!(std::mem::align_of::<Node>() == 4);

/// A closest hit: distance along the ray, barycentrics of the second and third vertex
/// (the first has 1 − b1 − b2), and the index of the triangle in the list given to
/// [`Bvh::build`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    pub b1: f32,
    pub b2: f32,
    pub prim: u32,
}

#[derive(Clone, Debug)]
pub struct Bvh {
    nodes: Vec<Node>,
    tris: Vec<[Vec3; 3]>,
    ids: Vec<u32>,
}

#[derive(Clone, Copy)]
struct Aabb {
    min: Vec3,
    max: Vec3,
}

impl Aabb {
    const EMPTY: Self = Self {
        min: Vec3::INFINITY,
        max: Vec3::NEG_INFINITY,
    };
    fn grow(&mut self, o: &Aabb) {
        self.min = self.min.min(o.min);
        self.max = self.max.max(o.max);
    }
    fn grow_point(&mut self, p: Vec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }
    fn area(&self) -> f32 {
        let d = self.max - self.min;
        if d.x < 0.0 {
            0.0
        } else {
            2.0 * (d.x * d.y + d.y * d.z + d.z * d.x)
        }
    }
}

struct Builder {
    bounds: Vec<Aabb>,
    centroids: Vec<Vec3>,
    order: Vec<u32>,
    nodes: Vec<Node>,
}

impl Bvh {
    /// Build over `tris`. Triangles with non-finite vertices are left out (they can never be
    /// hit); degenerate (zero-area) triangles stay in and are never hit.
    pub fn build(tris: &[[Vec3; 3]]) -> Self {
        let mut b = Builder {
            bounds: Vec::with_capacity(tris.len()),
            centroids: Vec::with_capacity(tris.len()),
            order: Vec::with_capacity(tris.len()),
            nodes: Vec::with_capacity(2 * tris.len() / MAX_LEAF + 1),
        };
        for (i, t) in tris.iter().enumerate() {
            let mut bb = Aabb::EMPTY;
            t.iter().for_each(|&p| bb.grow_point(p));
            b.bounds.push(bb);
            b.centroids.push((bb.min + bb.max) * 0.5);
            if t.iter().all(|p| p.is_finite()) {
                b.order.push(i as u32);
            }
        }
        let n = b.order.len();
        if n > 0 {
            b.build(0, n, 0);
        }
        let tris = b.order.iter().map(|&i| tris[i as usize]).collect();
        Self {
            nodes: b.nodes,
            tris,
            ids: b.order,
        }
    }

    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    pub fn triangle_count(&self) -> usize {
        self.tris.len()
    }

    /// World bounds of everything (min, max); empty for an empty BVH.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        self.nodes.first().map(|n| (n.min, n.max))
    }

    /// The closest hit with t in (t_min, t_max) along `origin + t·dir` (`dir` need not be
    /// unit; t is in its units).
    pub fn intersect(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> Option<Hit> {
        self.intersect_with(origin, dir, t_min, t_max, |_, _, _| true)
    }

    /// [`Self::intersect`] counting only hits that `accept(prim, b1, b2)` (alpha masks).
    pub fn intersect_with(
        &self,
        origin: Vec3,
        dir: Vec3,
        t_min: f32,
        t_max: f32,
        accept: impl Fn(u32, f32, f32) -> bool,
    ) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        let mut t_far = t_max;
        self.traverse(origin, dir, t_min, &mut t_far, |bvh, slot, ray, t_far| {
            if let Some((t, b1, b2)) = ray.hit(&bvh.tris[slot], t_min, *t_far)
                && accept(bvh.ids[slot], b1, b2)
            {
                *t_far = t;
                best = Some(Hit {
                    t,
                    b1,
                    b2,
                    prim: bvh.ids[slot],
                });
            }
            false
        });
        best
    }

    /// True when anything is hit with t in (t_min, t_max).
    pub fn occluded(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> bool {
        self.occluded_with(origin, dir, t_min, t_max, |_, _, _| true)
    }

    /// [`Self::occluded`] counting only hits that `accept(prim, b1, b2)` (alpha masks).
    pub fn occluded_with(
        &self,
        origin: Vec3,
        dir: Vec3,
        t_min: f32,
        t_max: f32,
        accept: impl Fn(u32, f32, f32) -> bool,
    ) -> bool {
        let mut t_far = t_max;
        let mut hit = false;
        self.traverse(origin, dir, t_min, &mut t_far, |bvh, slot, ray, t_far| {
            hit = ray
                .hit(&bvh.tris[slot], t_min, *t_far)
                .is_some_and(|(_, b1, b2)| accept(bvh.ids[slot], b1, b2));
            hit
        });
        hit
    }

    /// [`Self::intersect_with`] for up to 8 rays from one `origin` (the camera's rays):
    /// lane i is the ray along `dirs[i]` with t in (`t_min[i]`, ∞); lanes from `n` on and
    /// lanes whose ray [`Self::intersect_with`] would not trace (non-finite or zero
    /// direction) give `None`. The rays go down the tree together: each node's box is tested
    /// for all 8 at once ([`slab8`], lane for lane the arithmetic of [`slab`]), a subtree is
    /// entered when any ray's box test passes, and each leaf triangle is tested, by the same
    /// watertight test, for the rays that reached it. So each lane's hit is the closest one
    /// `intersect_with` finds for that ray; only where two accepted hits lie at exactly the
    /// same distance can the triangle differ (the first visited wins, and the visit order is
    /// the first active lane's, not each ray's own).
    pub fn intersect8_from(
        &self,
        origin: Vec3,
        dirs: &[Vec3; 8],
        t_min: &[f32; 8],
        n: usize,
        accept: impl Fn(u32, f32, f32) -> bool,
    ) -> [Option<Hit>; 8] {
        let mut best: [Option<Hit>; 8] = [None; 8];
        if self.nodes.is_empty() || !origin.is_finite() {
            return best;
        }
        let mut active = 0u32;
        for (i, d) in dirs.iter().enumerate().take(n.min(8)) {
            if d.is_finite() && *d != Vec3::ZERO {
                active |= 1 << i;
            }
        }
        if active == 0 {
            return best;
        }
        let rays: [WoopRay; 8] = std::array::from_fn(|i| {
            let d = if active >> i & 1 == 1 {
                dirs[i]
            } else {
                Vec3::Z
            };
            WoopRay::new(origin, d)
        });
        let on = |i: usize| active >> i & 1 == 1;
        // Inactive lanes test the box with harmless finite values; their bits are masked off.
        let inv: [Vec3; 8] =
            std::array::from_fn(|i| if on(i) { dirs[i].recip() } else { Vec3::ONE });
        let t_min_on: [f32; 8] = std::array::from_fn(|i| if on(i) { t_min[i] } else { 0.0 });
        let inv8 = [0, 1, 2].map(|a| F8::from(inv.map(|v| v[a])));
        let t_min8 = F8::from(t_min_on);
        let mut t_far = [f32::INFINITY; 8];
        let mut stack = [0u32; STACK];
        let mut sp = 0usize;
        let mut idx = 0usize;
        loop {
            let node = &self.nodes[idx];
            let mask = active & slab8(node, origin, &inv8, t_min8, F8::from(t_far));
            if mask != 0 {
                if node.count > 0 {
                    let first = node.offset as usize;
                    for slot in first..first + node.count as usize {
                        let mut m = mask;
                        while m != 0 {
                            let l = m.trailing_zeros() as usize;
                            m &= m - 1;
                            if let Some((t, b1, b2)) =
                                rays[l].hit(&self.tris[slot], t_min[l], t_far[l])
                                && accept(self.ids[slot], b1, b2)
                            {
                                t_far[l] = t;
                                best[l] = Some(Hit {
                                    t,
                                    b1,
                                    b2,
                                    prim: self.ids[slot],
                                });
                            }
                        }
                    }
                } else {
                    let lead = mask.trailing_zeros() as usize;
                    let (near, far) = node.children(idx, inv[lead][node.axis as usize] < 0.0);
                    stack[sp] = far as u32;
                    sp += 1;
                    idx = near;
                    continue;
                }
            }
            if sp == 0 {
                return best;
            }
            sp -= 1;
            idx = stack[sp] as usize;
        }
    }

    /// Visit the leaves the ray may hit, nearer child first; `leaf` returns true to stop.
    fn traverse(
        &self,
        origin: Vec3,
        dir: Vec3,
        t_min: f32,
        t_far: &mut f32,
        mut leaf: impl FnMut(&Self, usize, &WoopRay, &mut f32) -> bool,
    ) {
        if self.nodes.is_empty() || !origin.is_finite() || !dir.is_finite() || dir == Vec3::ZERO {
            return;
        }
        let ray = WoopRay::new(origin, dir);
        let inv = dir.recip();
        let neg = [inv.x < 0.0, inv.y < 0.0, inv.z < 0.0];
        let mut stack = [0u32; STACK];
        let mut sp = 0usize;
        let mut idx = 0usize;
        loop {
            let node = &self.nodes[idx];
            if slab(node, origin, inv, t_min, *t_far) {
                if node.count > 0 {
                    let first = node.offset as usize;
                    for slot in first..first + node.count as usize {
                        if leaf(self, slot, &ray, t_far) {
                            return;
                        }
                    }
                } else {
                    let (near, far) = node.children(idx, neg[node.axis as usize]);
                    stack[sp] = far as u32;
                    sp += 1;
                    idx = near;
                    continue;
                }
            }
            if sp == 0 {
                return;
            }
            sp -= 1;
            idx = stack[sp] as usize;
        }
    }
}

/// Conservative slab test (pbrt-v4: t_max scaled by 1 + 2γ₃).
#[inline]
fn slab(n: &Node, o: Vec3, inv: Vec3, t_min: f32, t_max: f32) -> bool {
    let t0 = (n.min - o) * inv;
    let t1 = (n.max - o) * inv;
    // NaN (0·∞ for a ray in a slab plane) must not cull: glam's min/max and
    // min/max_element pick the second operand of a NaN comparison, and the clamps by
    // t_min/t_max (`f32::max`/`min`) ignore a NaN operand.
    let lo = t0.min(t1);
    let hi = t0.max(t1);
    let enter = lo.max_element().max(t_min);
    let exit = hi.min_element().min(t_max) * (1.0 + 2.0 * gamma(3));
    enter <= exit
}

/// [`slab`] for 8 rays from one origin `o` (inverse directions per axis in `inv`): bit i
/// set where lane i's test passes. The same operations in the same order as [`slab`], with
/// its NaN behaviour: glam's `min`/`max`/`min_element`/`max_element` are `if a < b { a }
/// else { b }` (a NaN comparison picks the second operand) and the final clamps are
/// `f32::max`/`f32::min` (a NaN operand ignored), so each lane decides exactly as [`slab`]
/// would for that ray (tested on rays through box faces, edges and corners).
#[inline]
fn slab8(n: &Node, o: Vec3, inv: &[F8; 3], t_min: F8, t_max: F8) -> u32 {
    let lt = |a: F8, b: F8| select(a.simd_lt(b), a, b);
    let gt = |a: F8, b: F8| select(a.simd_gt(b), a, b);
    let axis = |a: usize| {
        let t0 = splat(n.min[a] - o[a]) * inv[a];
        let t1 = splat(n.max[a] - o[a]) * inv[a];
        (lt(t0, t1), gt(t0, t1))
    };
    let ((lx, hx), (ly, hy), (lz, hz)) = (axis(0), axis(1), axis(2));
    let enter = max_num8(gt(gt(lx, ly), lz), t_min);
    let exit = min_num8(lt(lt(hx, hy), hz), t_max) * splat(1.0 + 2.0 * gamma(3));
    mask_bits(enter.simd_le(exit))
}

#[inline]
fn gamma(n: i32) -> f32 {
    let e = f32::EPSILON * 0.5;
    (n as f32 * e) / (1.0 - n as f32 * e)
}

impl Builder {
    fn build(&mut self, first: usize, count: usize, depth: u32) -> usize {
        let me = self.nodes.len();
        let mut bb = Aabb::EMPTY;
        let mut cb = Aabb::EMPTY;
        for &i in &self.order[first..first + count] {
            bb.grow(&self.bounds[i as usize]);
            cb.grow_point(self.centroids[i as usize]);
        }
        self.nodes.push(Node {
            min: bb.min,
            offset: first as u32,
            max: bb.max,
            count: count as u16,
            axis: 0,
        });
        if count <= MAX_LEAF {
            return me;
        }
        let ext = cb.max - cb.min;
        let axis = if ext.x >= ext.y && ext.x >= ext.z {
            0
        } else if ext.y >= ext.z {
            1
        } else {
            2
        };
        let mut mid = first + count / 2;
        let mut split_found = false;
        if ext[axis] > 0.0 && depth < MEDIAN_DEPTH {
            let (lo, w) = (cb.min[axis], ext[axis]);
            let bin_of = |c: Vec3| (((c[axis] - lo) / w * BINS as f32) as usize).min(BINS - 1);
            let mut bins = [(Aabb::EMPTY, 0usize); BINS];
            for &i in &self.order[first..first + count] {
                let b = &mut bins[bin_of(self.centroids[i as usize])];
                b.0.grow(&self.bounds[i as usize]);
                b.1 += 1;
            }
            // Sweep: cost of splitting after bin k (left = 0..=k).
            let mut right_area = [0.0f32; BINS];
            let mut right_count = [0usize; BINS];
            let (mut acc, mut n) = (Aabb::EMPTY, 0);
            for k in (1..BINS).rev() {
                acc.grow(&bins[k].0);
                n += bins[k].1;
                right_area[k] = acc.area();
                right_count[k] = n;
            }
            let (mut acc, mut n) = (Aabb::EMPTY, 0);
            let mut best = (f32::INFINITY, 0usize);
            for k in 0..BINS - 1 {
                acc.grow(&bins[k].0);
                n += bins[k].1;
                if n == 0 || right_count[k + 1] == 0 {
                    continue;
                }
                let cost = acc.area() * n as f32 + right_area[k + 1] * right_count[k + 1] as f32;
                if cost < best.0 {
                    best = (cost, k);
                }
            }
            let leaf_cost = bb.area() * count as f32;
            // Traversal step ≈ one triangle test: SAH = 1 + cost / parent area.
            let split_cost = bb.area() + best.0;
            if best.0.is_finite() && (split_cost < leaf_cost || count > MAX_LEAF * 4) {
                let centroids = &self.centroids;
                let slice = &mut self.order[first..first + count];
                let left = partition(slice, |&i| bin_of(centroids[i as usize]) <= best.1);
                if left > 0 && left < count {
                    mid = first + left;
                    split_found = true;
                }
            } else if count <= MAX_LEAF * 4 {
                return me; // a leaf is cheaper than any split
            }
        }
        if !split_found {
            if ext[axis] == 0.0 && count <= MAX_LEAF * 4 {
                return me; // all centroids coincide: nothing to separate
            }
            let centroids = &self.centroids;
            let slice = &mut self.order[first..first + count];
            slice.select_nth_unstable_by(count / 2, |&a, &b| {
                centroids[a as usize][axis].total_cmp(&centroids[b as usize][axis])
            });
            mid = first + count / 2;
        }
        self.nodes[me].count = 0;
        self.nodes[me].axis = axis as u16;
        self.build(first, mid - first, depth + 1);
        let right = self.build(mid, first + count - mid, depth + 1);
        self.nodes[me].offset = right as u32;
        me
    }
}

/// In-place partition: elements satisfying `pred` first; returns how many.
fn partition<T>(s: &mut [T], pred: impl Fn(&T) -> bool) -> usize {
    let mut k = 0;
    for i in 0..s.len() {
        if pred(&s[i]) {
            s.swap(i, k);
            k += 1;
        }
    }
    k
}

/// A ray prepared for the watertight test: the axis permutation and shear that carry the
/// direction to +z.
struct WoopRay {
    o: Vec3,
    k: [usize; 3],
    s: Vec3,
}

impl WoopRay {
    fn new(o: Vec3, d: Vec3) -> Self {
        let a = d.abs();
        let kz = if a.x >= a.y && a.x >= a.z {
            0
        } else if a.y >= a.z {
            1
        } else {
            2
        };
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
        if d[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        let s = Vec3::new(d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz]);
        Self {
            o,
            k: [kx, ky, kz],
            s,
        }
    }

    /// (t, b1, b2) for a hit with t in (t_min, t_max).
    #[inline]
    fn hit(&self, tri: &[Vec3; 3], t_min: f32, t_max: f32) -> Option<(f32, f32, f32)> {
        let [kx, ky, kz] = self.k;
        let a = tri[0] - self.o;
        let b = tri[1] - self.o;
        let c = tri[2] - self.o;
        let ax = a[kx] - self.s.x * a[kz];
        let ay = a[ky] - self.s.y * a[kz];
        let bx = b[kx] - self.s.x * b[kz];
        let by = b[ky] - self.s.y * b[kz];
        let cx = c[kx] - self.s.x * c[kz];
        let cy = c[ky] - self.s.y * c[kz];
        let mut u = cx * by - cy * bx;
        let mut v = ax * cy - ay * cx;
        let mut w = bx * ay - by * ax;
        if u == 0.0 || v == 0.0 || w == 0.0 {
            // On an edge in f32: redo the edge functions in f64 (as the paper suggests).
            let (ax, ay, bx, by, cx, cy) = (
                ax as f64, ay as f64, bx as f64, by as f64, cx as f64, cy as f64,
            );
            u = (cx * by - cy * bx) as f32;
            v = (ax * cy - ay * cx) as f32;
            w = (bx * ay - by * ax) as f32;
        }
        if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
            return None;
        }
        let det = u + v + w;
        if det == 0.0 || !det.is_finite() {
            return None;
        }
        let az = self.s.z * a[kz];
        let bz = self.s.z * b[kz];
        let cz = self.s.z * c[kz];
        let t_scaled = u * az + v * bz + w * cz;
        let inv = 1.0 / det;
        let t = t_scaled * inv;
        if !(t > t_min && t < t_max) {
            return None;
        }
        Some((t, v * inv, w * inv))
    }
}
