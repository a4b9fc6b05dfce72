//! Shadows: the stage between the vertex transform and shading that decides how much of each
//! punctual light reaches a shaded point.
//!
//! Takes: the [`Scene`] (its shadow-casting meshes and lights, the camera) and the frame
//! size. Produces: [`Shadows`] — per light either nothing (it casts no shadow) or its
//! shadow maps ([`map`]): one orthographic map for a directional light, one perspective
//! map for a spot light (cone half-angle ≤ 60°), six perspective cube faces for a point
//! light or a wider spot; and the lookup the shader calls per light and span
//! ([`Shadows::visibility8`], filtered by [`filter`]).
//!
//! Fitting: a directional light's map covers, in light space, the intersection of the
//! camera frustum (cut at the farthest visible receiver) and the bounding boxes of the
//! meshes the camera can see — a tight fit, one map; its depth range covers every caster
//! between the light and those receivers. Which meshes are "visible" is decided here by
//! their boxes against the camera frustum (whatever the frame's own culling switch), so
//! skips on or off give the same map. Spot maps open to the cone's angle; cube faces to
//! a little more than 90° so that a filter kernel near a face edge stays inside its face.
//!
//! Sizes follow the receivers' texel density ([`Density`]): a map texel measures
//! [`PIXELS_PER_TEXEL`] (2) screen pixels' footprint at the centre of the visible caster
//! nearest to the eye — for a directional map over its fitted extent, for a spot map or a
//! cube face at that point's depth from the light — in whole 64-texel tiles, clamped to
//! [[`MIN_MAP`], [`MAX_MAP`]] (cube faces to [`MAX_FACE`]). Small images therefore get
//! small maps (`shadows` at 160×90: 192, 128 and 6 × 128 texels) and a frame's shadows
//! look the same at every size. The directional fit is also cut to the casters'
//! light-space rectangle (plus [`FIT_PAD`] texels for the widest kernel): a receiver
//! outside it has no caster towards the light. `shadows` at 1080p: 704, 768 and 6 × 512
//! texels (2.6 M) where the frame-size rule gave 2048, 1024 and 6 × 512 (6.8 M); FLIP
//! against the visibility-on reference moved by +0.0003 at 640×360 (docs/shadows.md,
//! "Measured"). With 2048, 2048 and 6 × 1024 (the old rule's caps raised) the pass took
//! 3.5× longer (247 ms → 71 ms).
//!
//! Casters: a mesh that is a closed, outward surface ([`map::closed_outward`], decided
//! once per frame) is drawn with its back faces culled into every map whose light is
//! outside its box (for a perspective map, also farther than 4 near-plane distances, so
//! the near plane cannot open it): the same depth for half the triangles (see [`map`]).
//! A cube face that no visible receiver's box can pick in the lookup ([`face_used`]) is
//! left empty without drawing: no lookup reads it (`spheres`: 3 of the point light's 6).
//!
//! Off (scene `shadows = off`), or when no light casts a shadow, [`prepare`] returns `None`
//! and the frame is exactly the unshadowed one (the shader's light loop is unchanged).

pub mod filter;
pub mod map;

use crate::scene::{Light, LightKind, Mesh, Scene};
use crate::simd::{F8, V3x8, select};
use filter::Soft;
use glam::{Mat4, Vec3};
use map::{Projection, ShadowMap};

/// The shadow maps of one light.
pub struct LightShadow {
    /// One map, or six cube faces (+X, −X, +Y, −Y, +Z, −Z).
    pub maps: Vec<ShadowMap>,
    /// The light's position when `maps` is a cube.
    pub cube_at: Option<Vec3>,
    pub soft: Soft,
}

/// Counters of the shadow stage (for the stage report).
#[derive(Clone, Copy, Debug, Default)]
pub struct ShadowCounters {
    /// Lights with shadow maps.
    pub lights: u64,
    /// Maps drawn (a cube is six).
    pub maps: u64,
    /// Texels of all maps.
    pub texels: u64,
    /// Triangles set up over all maps.
    pub raster_tris: u64,
    /// Caster meshes skipped (not casting, or outside a map's frustum), over all maps.
    pub meshes_skipped: u64,
    /// Back faces culled (closed casters, light outside), over all maps.
    pub back_faces_culled: u64,
}

/// What every map needs to know of the casters.
struct Casters<'a> {
    /// The union of the casting meshes' world boxes.
    bounds: (Vec3, Vec3),
    /// Per mesh: casts and is a closed, outward surface ([`map::closed_outward`]).
    closed: &'a [bool],
    /// Per mesh: its world box.
    boxes: &'a [Option<(Vec3, Vec3)>],
}

impl Casters<'_> {
    /// Per mesh: draw front faces only into a perspective map at `pos` with this `near`
    /// plane — closed, and `pos` farther than 4·near from its box (outside it, and the
    /// near plane, at most √(1 + 2·2.25²)·near ≈ 3.4·near from the light inside the widest
    /// frustum, a 132° spot, cannot cut it).
    fn front_only_from(&self, pos: Vec3, near: f32) -> Vec<bool> {
        self.closed
            .iter()
            .zip(self.boxes)
            .map(|(&c, b)| {
                c && b.is_some_and(|(lo, hi)| {
                    let d = (pos.clamp(lo, hi) - pos).length();
                    d > 4.0 * near
                })
            })
            .collect()
    }
}

/// The frame's shadow maps, indexed like `scene.lights`.
pub struct Shadows {
    pub lights: Vec<Option<LightShadow>>,
    pub counters: ShadowCounters,
}

/// Cube faces: (axis, up), the Vulkan/D3D cube face order.
const CUBE: [(Vec3, Vec3); 6] = [
    (Vec3::X, Vec3::NEG_Y),
    (Vec3::NEG_X, Vec3::NEG_Y),
    (Vec3::Y, Vec3::Z),
    (Vec3::NEG_Y, Vec3::NEG_Z),
    (Vec3::Z, Vec3::NEG_Y),
    (Vec3::NEG_Z, Vec3::NEG_Y),
];
/// Cube faces open to 2·atan(CUBE_MARGIN) (> 90°).
const CUBE_MARGIN: f32 = 1.125;
/// Widest spot cone (half-angle, degrees) drawn into one map; wider ones use a cube.
const SPOT_MAX_HALF_ANGLE: f32 = 60.0;

/// True when the frame needs a shadow pass.
pub fn wanted(scene: &Scene) -> bool {
    scene.shadows
        && scene.lights.iter().any(|l| l.cast_shadows)
        && scene.meshes.iter().any(|m| m.cast_shadows.0)
}

/// Largest side of a directional or spot map, texels.
pub const MAX_MAP: u32 = 2048;
/// Largest side of a cube face, texels (six of them per light).
pub const MAX_FACE: u32 = 512;
/// Smallest side of any map, texels: two raster tiles, more than twice [`FIT_PAD`].
pub const MIN_MAP: u32 = 128;
/// Screen pixels per map texel at the density's reference point ([`Density`]).
pub const PIXELS_PER_TEXEL: f32 = 2.0;
/// Texels a directional map extends past the casters' light-space rectangle: more than
/// the farthest tap ([`filter::MAX_FILTER`] × [`filter::TAP_REACH`] = 29.6) plus the
/// floor, so a receiver outside the map (lit) has no tap that could reach a caster.
pub const FIT_PAD: u32 = 32;

/// How fine the maps must be: a map texel at `at` should measure `texel` world units —
/// [`PIXELS_PER_TEXEL`] screen pixels there. `at` is the centre of the box of the visible
/// caster nearest to the eye (all casters when none is visible): where the shadows the
/// camera sees are finest, taken at a mesh's centre rather than its box's nearest point,
/// which a casting floor under the camera puts at the eye. A pixel's footprint there is
/// its distance × 2·tan(½ fov) / height.
#[derive(Clone, Copy, Debug)]
pub struct Density {
    pub at: Vec3,
    pub texel: f32,
    /// The smallest side a map gets ([`MIN_MAP`], or the caller's floor: [`prepare_min`]).
    pub min: u32,
}

impl Density {
    /// The density of a `height`-pixel frame of `scene`'s camera whose casters' boxes
    /// are `boxes` (None when `boxes` is empty).
    pub fn of(scene: &Scene, height: u32, boxes: &[(Vec3, Vec3)]) -> Option<Density> {
        let cam = &scene.camera;
        let (at, dist) = boxes
            .iter()
            .map(|&(lo, hi)| {
                let c = (lo + hi) * 0.5;
                (c, (c - cam.eye).length())
            })
            .filter(|(_, d)| d.is_finite())
            .min_by(|a, b| a.1.total_cmp(&b.1))?;
        let t = (cam.fov_y.to_radians() * 0.5).tan();
        Some(Density {
            at,
            texel: PIXELS_PER_TEXEL * dist.max(cam.near) * 2.0 * t / height.max(1) as f32,
            min: MIN_MAP,
        })
    }

    /// The side, texels, of a map that spans `extent` world units at the density's
    /// texel size: rounded up to whole raster tiles (the map's size as drawn), clamped to
    /// `[min, max]` (both multiples of the tile; an extent of 0 or NaN gets `min`).
    pub fn side(&self, extent: f32, max: u32) -> u32 {
        let tile = crate::raster::tile::TILE;
        let min = self.min.min(max);
        let n = (extent / self.texel / tile as f32).ceil();
        if n.is_finite() && n > 0.0 {
            ((n.min(max as f32) as u32) * tile).clamp(min, max)
        } else {
            min
        }
    }
}

/// World-space bounding box of a mesh (its object box's corners transformed).
fn world_box(m: &Mesh) -> Option<(Vec3, Vec3)> {
    let (lo, hi) = m.bounds();
    if !(lo.is_finite() && hi.is_finite()) {
        return None;
    }
    let (mut a, mut b) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
    for i in 0..8 {
        let c = Vec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        );
        let w = m.transform.transform_point3(c);
        a = a.min(w);
        b = b.max(w);
    }
    (a.is_finite() && b.is_finite()).then_some((a, b))
}

fn corners(lo: Vec3, hi: Vec3) -> [Vec3; 8] {
    std::array::from_fn(|i| {
        Vec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        )
    })
}

/// Draw the shadow maps of `scene` for a `width × height` frame; `None` when no light
/// casts a shadow (or shadows are off).
pub fn prepare(scene: &Scene, width: u32, height: u32) -> Option<Shadows> {
    prepare_min(scene, width, height, MIN_MAP)
}

/// [`prepare`] with maps of at least `min` texels a side (rounded up to whole tiles;
/// cube faces at most [`MAX_FACE`]): image-light occlusion keeps the 512 its figures were
/// measured with.
pub fn prepare_min(scene: &Scene, width: u32, height: u32, min: u32) -> Option<Shadows> {
    if !wanted(scene) {
        return None;
    }
    let cam = &scene.camera;
    let aspect = width as f32 / height as f32;
    let view_proj = cam.projection(aspect) * cam.view();
    let boxes: Vec<Option<(Vec3, Vec3)>> = scene.meshes.iter().map(world_box).collect();
    // Everything that casts (for depth ranges and near planes), and what of it is seen.
    let (mut cast_lo, mut cast_hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
    let (mut seen, mut all) = (Vec::new(), Vec::new());
    for (m, b) in scene.meshes.iter().zip(&boxes) {
        if let (true, Some((lo, hi))) = (m.cast_shadows.0, b) {
            cast_lo = cast_lo.min(*lo);
            cast_hi = cast_hi.max(*hi);
            all.push((*lo, *hi));
            if !crate::raster::transform::frustum_culls(m, view_proj) {
                seen.push((*lo, *hi));
            }
        }
    }
    let density =
        Density::of(scene, height, if seen.is_empty() { &all } else { &seen }).map(|d| Density {
            min: min.div_ceil(crate::raster::tile::TILE) * crate::raster::tile::TILE,
            ..d
        });
    // Receivers: the meshes whose boxes the camera frustum can see.
    let receivers: Vec<(Vec3, Vec3)> = scene
        .meshes
        .iter()
        .zip(&boxes)
        .filter(|(m, _)| !crate::raster::transform::frustum_culls(m, view_proj))
        .filter_map(|(_, b)| *b)
        .collect();
    // Closed, outward casters (back faces culled where the light is outside them).
    let closed: Vec<bool> = {
        use rayon::prelude::*;
        scene
            .meshes
            .par_iter()
            .map(|m| m.cast_shadows.0 && map::closed_outward(m))
            .collect()
    };
    let casters = Casters {
        bounds: (cast_lo, cast_hi),
        closed: &closed,
        boxes: &boxes,
    };
    let mut counters = ShadowCounters::default();
    let lights = scene
        .lights
        .iter()
        .map(|l| {
            if !l.cast_shadows || !cast_lo.is_finite() || receivers.is_empty() {
                return None;
            }
            let s = light_maps(scene, l, density?, &receivers, &casters, aspect)?;
            counters.lights += 1;
            for m in &s.maps {
                counters.maps += 1;
                counters.texels += (m.size as u64).pow(2);
                counters.raster_tris += m.counters.raster_tris;
                counters.meshes_skipped += m.counters.meshes_skipped;
                counters.back_faces_culled += m.counters.culled_backface;
            }
            Some(s)
        })
        .collect();
    Some(Shadows { lights, counters })
}

/// A right-handed view matrix at `eye` looking along the unit `axis` (view −Z), with `up`
/// (not parallel to `axis`) as view +Y.
fn look_to(eye: Vec3, axis: Vec3, up: Vec3) -> Mat4 {
    let b = -axis;
    let r = up.cross(b).normalize();
    let u = b.cross(r);
    Mat4::from_cols(
        glam::Vec4::new(r.x, u.x, b.x, 0.0),
        glam::Vec4::new(r.y, u.y, b.y, 0.0),
        glam::Vec4::new(r.z, u.z, b.z, 0.0),
        glam::Vec4::new(-r.dot(eye), -u.dot(eye), -b.dot(eye), 1.0),
    )
}

/// [`look_to`] with an up vector chosen away from `axis`.
fn look(eye: Vec3, axis: Vec3) -> Mat4 {
    let up = if axis.y.abs() > 0.99 {
        Vec3::Z
    } else {
        Vec3::Y
    };
    look_to(eye, axis, up)
}

/// Reversed infinite perspective, square aspect (z/w = near / d, as the camera's).
fn perspective(fov: f32, near: f32) -> Mat4 {
    let f = 1.0 / (fov * 0.5).tan();
    Mat4::from_cols(
        glam::Vec4::new(f, 0.0, 0.0, 0.0),
        glam::Vec4::new(0.0, f, 0.0, 0.0),
        glam::Vec4::new(0.0, 0.0, 0.0, -1.0),
        glam::Vec4::new(0.0, 0.0, near, 0.0),
    )
}

fn light_maps(
    scene: &Scene,
    l: &Light,
    density: Density,
    receivers: &[(Vec3, Vec3)],
    cast: &Casters,
    aspect: f32,
) -> Option<LightShadow> {
    let casters = cast.bounds;
    let extent = (casters.1 - casters.0).length().max(1e-3);
    let near_for = |pos: Vec3| {
        // The nearest caster distance bounds the near plane; never closer than 1e-4 of the
        // scene (depth precision) nor farther than 5 cm-equivalents of it.
        let d = corners(casters.0, casters.1)
            .iter()
            .map(|c| (*c - pos).length())
            .fold(f32::INFINITY, f32::min);
        let inside = pos.cmpge(casters.0).all() && pos.cmple(casters.1).all();
        let d = if inside { 0.0 } else { d };
        (d * 0.5).clamp(extent * 1e-4, extent * 0.01)
    };
    match l.kind {
        LightKind::Directional { direction } => {
            let axis = direction.try_normalize()?;
            let soft = if l.size > 0.0 {
                Soft::Angle((l.size * 0.5).min(1.5).tan())
            } else {
                Soft::Hard
            };
            Some(LightShadow {
                maps: vec![directional_map(
                    scene,
                    axis,
                    density,
                    receivers,
                    cast,
                    aspect,
                    soft == Soft::Hard,
                )?],
                cube_at: None,
                soft,
            })
        }
        LightKind::Point { position, .. } => {
            let soft = radius_soft(l.size);
            Some(cube(
                scene,
                cast,
                position,
                near_for(position),
                density,
                soft,
                receivers,
            ))
        }
        LightKind::Spot {
            position,
            direction,
            cos_outer,
            ..
        } => {
            let soft = radius_soft(l.size);
            let near = near_for(position);
            let half = cos_outer.clamp(-1.0, 1.0).acos();
            let axis = direction.try_normalize()?;
            if half.to_degrees() > SPOT_MAX_HALF_ANGLE {
                return Some(cube(scene, cast, position, near, density, soft, receivers));
            }
            // Open a little wider than the cone, so the kernel at its edge stays inside.
            let fov = (2.0 * half * 1.1).max(1e-3);
            let proj = perspective(fov, near);
            let vp = proj * look(position, axis);
            // The texel at the density's point measures its texel: per unit depth,
            // texel / depth there.
            let depth = (density.at - position).dot(axis).max(near);
            let size = density.side(2.0 * (fov * 0.5).tan() * depth, MAX_MAP);
            let texel = 2.0 * (fov * 0.5).tan() / size as f32;
            Some(LightShadow {
                maps: vec![map::render(
                    &scene.meshes,
                    &cast.front_only_from(position, near),
                    soft == Soft::Hard,
                    vp,
                    Projection::Perspective { near },
                    size,
                    position,
                    axis,
                    texel,
                )],
                cube_at: None,
                soft,
            })
        }
    }
}

fn radius_soft(r: f32) -> Soft {
    if r > 0.0 && r.is_finite() {
        Soft::Radius(r)
    } else {
        Soft::Hard
    }
}

#[allow(clippy::too_many_arguments)]
fn cube(
    scene: &Scene,
    cast: &Casters,
    position: Vec3,
    near: f32,
    density: Density,
    soft: Soft,
    receivers: &[(Vec3, Vec3)],
) -> LightShadow {
    let front_only = cast.front_only_from(position, near);
    // The depth of the density's point in the face that holds it.
    let depth = (density.at - position).abs().max_element().max(near);
    let face = density.side(2.0 * CUBE_MARGIN * depth, MAX_FACE);
    let fov = 2.0 * CUBE_MARGIN.atan();
    let proj = perspective(fov, near);
    let texel = 2.0 * CUBE_MARGIN / face as f32;
    let maps = CUBE
        .iter()
        .enumerate()
        .map(|(f, &(axis, up))| {
            let vp = proj * look_to(position, axis, up);
            let used = receivers
                .iter()
                .any(|&(lo, hi)| face_used(f, position, lo, hi));
            let meshes: &[Mesh] = if used { &scene.meshes } else { &[] };
            map::render(
                meshes,
                &front_only,
                soft == Soft::Hard,
                vp,
                Projection::Perspective { near },
                face,
                position,
                axis,
                texel,
            )
        })
        .collect();
    LightShadow {
        maps,
        cube_at: Some(position),
        soft,
    }
}

/// The cube face a lookup at offset `d` from the light reads (the scalar rule; the 8-lane
/// [`Shadows::visibility8`] picks the same per lane): the axis of the largest |d|, ties
/// to x then y, + for d ≥ 0.
pub fn cube_face(d: Vec3) -> usize {
    let a = d.abs();
    if a.x >= a.y && a.x >= a.z {
        if d.x >= 0.0 { 0 } else { 1 }
    } else if a.y >= a.z {
        if d.y >= 0.0 { 2 } else { 3 }
    } else if d.z >= 0.0 {
        4
    } else {
        5
    }
}

/// Whether a lookup at some point of the box `lo..hi` can pick cube face `f` (the face of
/// the largest |coordinate| of p − `c`, [`Shadows::visibility8`]): a face no visible
/// receiver picks is drawn with no casters (every texel [`map::EMPTY`]), since no lookup
/// reads it. A box is a product of intervals, so the test is exact for the box: face ±a
/// is possible iff some a-coordinate of the right sign is at least the smallest |other
/// coordinate| over the box on both other axes (ties counted, so it errs towards
/// drawing). The box is grown by 1% of its diagonal and 10⁻⁴ of its distance, for
/// shaded positions a rounding error outside their mesh's box.
pub fn face_used(f: usize, c: Vec3, lo: Vec3, hi: Vec3) -> bool {
    let grow = (hi - lo).length() * 0.01 + ((lo + hi) * 0.5 - c).length() * 1e-4;
    let (lo, hi) = (lo - c - Vec3::splat(grow), hi - c + Vec3::splat(grow));
    let a = f / 2;
    // The largest |coordinate| of the right sign along the face's axis.
    let reach = if f.is_multiple_of(2) { hi[a] } else { -lo[a] };
    let min_abs = |k: usize| {
        if lo[k] <= 0.0 && hi[k] >= 0.0 {
            0.0
        } else {
            lo[k].abs().min(hi[k].abs())
        }
    };
    reach >= 0.0 && (0..3).all(|k| k == a || reach >= min_abs(k))
}

/// The orthographic map of a directional light travelling along `axis`, fitted to what the
/// camera sees of the receivers.
fn directional_map(
    scene: &Scene,
    axis: Vec3,
    density: Density,
    receivers: &[(Vec3, Vec3)],
    cast: &Casters,
    aspect: f32,
    windows: bool,
) -> Option<ShadowMap> {
    let casters = cast.bounds;
    let cam = &scene.camera;
    let (right, up, back) = cam.basis();
    let fwd = -back;
    // Receivers' box (union) and how deep the camera sees into it.
    let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
    for (a, b) in receivers {
        lo = lo.min(*a);
        hi = hi.max(*b);
    }
    let rc = corners(lo, hi);
    let far = rc
        .iter()
        .map(|c| (*c - cam.eye).dot(fwd))
        .fold(cam.near, f32::max);
    let t = (cam.fov_y.to_radians() * 0.5).tan();
    let mut frustum = Vec::with_capacity(8);
    for d in [cam.near, far] {
        for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
            frustum.push(cam.eye + (fwd + right * (sx * t * aspect) + up * (sy * t)) * d);
        }
    }
    let view = look(Vec3::ZERO, axis);
    let bounds2 = |pts: &[Vec3]| {
        pts.iter().fold(
            (glam::Vec2::INFINITY, glam::Vec2::NEG_INFINITY),
            |(a, b), p| {
                let q = view.transform_point3(*p).truncate();
                (a.min(q), b.max(q))
            },
        )
    };
    let (flo, fhi) = bounds2(&frustum);
    let (rlo, rhi) = bounds2(&rc);
    // A receiver outside the casters' light-space rectangle has nothing between it and
    // the light: the map covers only their overlap (plus FIT_PAD texels, below).
    let (clo, chi) = bounds2(&corners(casters.0, casters.1));
    let (xlo, xhi) = (flo.max(rlo).max(clo), fhi.min(rhi).min(chi));
    if !(xlo.x < xhi.x && xlo.y < xhi.y && xlo.is_finite() && xhi.is_finite()) {
        return None;
    }
    // Depth range along the light: every caster in front of the farthest receiver.
    let depth = |p: Vec3| p.dot(axis);
    let cc = corners(casters.0, casters.1);
    let dmin = cc.iter().copied().map(depth).fold(f32::INFINITY, f32::min);
    let dmax = rc
        .iter()
        .copied()
        .map(depth)
        .fold(f32::NEG_INFINITY, f32::max);
    let pad = (dmax - dmin).abs().max(1e-3) * 0.01;
    let (near, far) = (dmin - pad, dmax + pad);
    // Square texels: the larger side decides the texel size; FIT_PAD texels more on
    // every side, so the kernel of a receiver just outside the casters' rectangle is in
    // the map (the old one-texel rounding margin is inside the pad's slack).
    let c = (xlo + xhi) * 0.5;
    let extent = (xhi - xlo).max_element();
    let pad = 2 * FIT_PAD;
    let size = density.side(extent, MAX_MAP - pad) + pad;
    let half = extent * 0.5 * size as f32 / (size - pad) as f32;
    // Light space: x, y from `view`; depth d = p·axis. Clip: x' = (x − cx)/half,
    // z' = (far − d)/(far − near), w = 1.
    let ortho = Mat4::from_cols(
        glam::Vec4::new(1.0 / half, 0.0, 0.0, 0.0),
        glam::Vec4::new(0.0, 1.0 / half, 0.0, 0.0),
        glam::Vec4::new(0.0, 0.0, 1.0 / (far - near), 0.0),
        glam::Vec4::new(-c.x / half, -c.y / half, 0.0, 1.0),
    );
    // view·p has z = −d (looking along −Z = axis); z' = (far + z)/(far − near) when far
    // is folded into the constant term.
    let shift = Mat4::from_cols(
        glam::Vec4::X,
        glam::Vec4::Y,
        glam::Vec4::Z,
        glam::Vec4::new(0.0, 0.0, far, 1.0),
    );
    let vp = ortho * shift * view;
    // The near plane lies before every caster, the light at infinity: every closed
    // caster is drawn front faces only.
    Some(map::render(
        &scene.meshes,
        cast.closed,
        windows,
        vp,
        Projection::Ortho { near, far },
        size,
        Vec3::ZERO,
        axis,
        2.0 * half / size as f32,
    ))
}

impl Shadows {
    /// Visibility of light `li` at 8 points (1 where it casts no shadow); see [`filter`].
    #[inline]
    pub fn visibility8(&self, li: usize, p: V3x8, n: V3x8, l: V3x8, x: u32, y: u32) -> F8 {
        self.visibility8_with(li, p, n, l, x, y, true)
    }

    /// [`Shadows::visibility8`], with the soft lights' per-span early-out
    /// ([`filter::visibility8_with`]) on or off (off: the test oracle).
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub fn visibility8_with(
        &self,
        li: usize,
        p: V3x8,
        n: V3x8,
        l: V3x8,
        x: u32,
        y: u32,
        span_test: bool,
    ) -> F8 {
        let Some(Some(s)) = self.lights.get(li) else {
            return F8::ONE;
        };
        match s.cube_at {
            None => filter::visibility8_with(&s.maps[0], s.soft, p, n, l, x, y, span_test),
            Some(c) => {
                let d = p - V3x8::splat(c);
                let (ax, ay, az) = (d.x.abs(), d.y.abs(), d.z.abs());
                let xm = ax.simd_ge(ay) & ax.simd_ge(az);
                let ym = !xm & ay.simd_ge(az);
                let zm = !xm & !ym;
                let pos = |v: F8| v.simd_ge(F8::ZERO);
                let masks = [
                    xm & pos(d.x),
                    xm & !pos(d.x),
                    ym & pos(d.y),
                    ym & !pos(d.y),
                    zm & pos(d.z),
                    zm & !pos(d.z),
                ];
                let mut vis = F8::ONE;
                for (f, m) in masks.iter().enumerate() {
                    if m.to_bitmask() != 0 {
                        let v =
                            filter::visibility8_with(&s.maps[f], s.soft, p, n, l, x, y, span_test);
                        vis = select(*m, v, vis);
                    }
                }
                vis
            }
        }
    }

    /// Whether every lookup of light `li` at a point of the world box `lo..hi` returns 1
    /// ([`filter::box_lit`]; for a cube, on every face a point of the box can pick):
    /// the shader then skips them for a tile whose visible points the box holds.
    /// Conservative: `false` when unsure.
    pub fn box_lit(&self, li: usize, lo: Vec3, hi: Vec3) -> bool {
        if !self.may_box_lit(li) {
            return false;
        }
        let Some(Some(s)) = self.lights.get(li) else {
            return true;
        };
        match s.cube_at {
            None => filter::box_lit(&s.maps[0], s.soft, lo, hi),
            Some(c) => (0..6)
                .all(|f| !face_used(f, c, lo, hi) || filter::box_lit(&s.maps[f], s.soft, lo, hi)),
        }
    }

    /// Whether [`Shadows::box_lit`] can return true for light `li` (a soft light's maps,
    /// which have the min/max pyramid; a light without a map is always lit): the shader
    /// skips the boxes of smaller blocks when no light of a tile passes this.
    pub fn may_box_lit(&self, li: usize) -> bool {
        match self.lights.get(li) {
            Some(Some(s)) => s.soft != Soft::Hard,
            _ => true,
        }
    }

    /// Scalar twin of [`Shadows::visibility8`] for one point at pixel (x, y).
    pub fn visibility(&self, li: usize, p: Vec3, n: Vec3, l: Vec3, x: u32, y: u32) -> f32 {
        let Some(Some(s)) = self.lights.get(li) else {
            return 1.0;
        };
        let f = s.cube_at.map_or(0, |c| cube_face(p - c));
        filter::visibility(&s.maps[f], s.soft, p, n, l, x, y)
    }
}
