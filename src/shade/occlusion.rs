//! Image-light occlusion: the environment split into a few lobes, each shadow-mapped.
//!
//! Takes: the scene and its image light (the cleaned equirectangular map). Produces: an
//! [`Occlusion`] — the map's brightest region as a directional [`EnvLobe`] (direction,
//! irradiance it delivers on a surface facing it, angular diameter), plus the rest of the
//! map as five wide lobes (four sky quadrants and the ground, [`Region`]), each with a
//! shadow map drawn through the public shadow API ([`crate::shadow::prepare`] on a scene
//! holding only those lights, so the maps, bias and PCSS are the punctual lights' own), and
//! the shader hook [`Occlusion::occluded8`] which removes, where a lobe is blocked, the
//! light that lobe contributed to the unoccluded image-light term. The glTF occlusion map
//! still multiplies the result (shade's `e * ao`): the two combine as a product.
//!
//! Why this form: against the path tracer with visibility on, the image light's error is
//! dominated by *directional* environment shadows — the sun of `esplanade` on the bunny and
//! the floor, the bright sky of `park` behind the `shadows` scene's spheres (docs/shadows.md,
//! heat maps) — and by the ground half of the map lighting a model from below, through the
//! floor it stands on. Energy is kept without editing the prepared cubes: every lobe stays
//! in the split sum, and only the *blocked* fraction (1 − visibility) of its contribution,
//! evaluated as a directional light with the BRDF's lobe widened by the region's angular
//! size, is subtracted (clamped at 0 per channel). Unshadowed pixels are therefore
//! bit-identical to the unoccluded image. The ground lobe's map is drawn with every mesh
//! casting (a floor with `cast_shadows = false` still hides the ground from what stands on
//! it: the environment's visibility is the true one, like the path tracer's); the sky
//! lobes keep the meshes' switches (a floor cannot hide the sky from what is above it).
//!
//! Measured (2026-12-18, rasterizer at default settings vs `specula reference
//! --visibility on`; FLIP mean; reference noise = its mean relative standard error;
//! docs/shadows.md has the commands):
//!
//! | occlusion | `shadows` 320×180 (noise 0.0049) | `bunny` 160×90 (0.0195) | `suzanne` 160×90 (0.0145) |
//! |---|---|---|---|
//! | off (today's image) | 0.0545 | 0.1266 | 0.0907 |
//! | dominant lobe only | 0.0391 | 0.1146 | 0.0909 |
//! | dominant + 4 sky quadrants + ground (default when on) | **0.0294** | **0.0925** | 0.1002 |
//!
//! The remainder lobes halve the `shadows` error again over the lobe alone and cut the
//! bunny's by a fifth; on `suzanne` (gold metal) they cost 0.009: a wide lobe's blocked
//! specular is subtracted at the lobe's centre with a widened BRDF, where the reference's
//! occluded reflections follow the mirror direction. Not built, so not measured: isotropic
//! AO traced against the path tracer's BVH (the BVH is the path tracer's, a renderer group
//! the rasterizer may not import, tests/layers.rs) and a horizon-based AO on the depth buffer
//! (the tile pipeline shades a tile without its neighbours' depth). Cost, `shadows` at
//! 1920×1080 on the loaded 2-core machine: see docs/shadows.md — well above the issue's
//! budget; the maps of the wide lobes are drawn at a quarter of the frame's map size.
//!
//! The extraction (`extract_all`) sums the map into cells of at most 128 × 64 (solid-angle
//! weighted, in f64, cell rows in parallel and added in order, so the result does not
//! depend on the thread count), takes the cell of highest radiance, and gathers the cells
//! within [`LOBE_CONE_DEG`] of it whose luminance is at least [`LOBE_REL`] of the peak's and
//! [`LOBE_OVER_MEAN`] × the map's mean. Maps without such a region (uniform, studio-like
//! flat light) give no lobe: the pass is skipped. The other cells go to the sky quadrant
//! (by the signs of their centre's x and z, map frame) or the ground (centre below the
//! horizon); a remainder lobe under [`REST_MIN_FRACTION`] of the power is not drawn.

use crate::brdf::{BrdfParams, BrdfParams8, Geometry, KMode, Surface8, eval_cos, eval_cos8};
use crate::env::{EnvMap, luminance_f64 as luminance};
use crate::scene::{Light, LightKind, Scene};
use crate::shadow::Shadows;
use crate::simd::{F8, V3x8, splat};
use glam::{DVec3, Vec3};
use rayon::prelude::*;

/// Cells of the map within this angle of the brightest cell may join the lobe (degrees).
pub const LOBE_CONE_DEG: f64 = 35.0;
/// A cell joins the lobe when its luminance is at least this fraction of the peak's …
pub const LOBE_REL: f64 = 0.2;
/// … and at least this multiple of the map's mean luminance.
pub const LOBE_OVER_MEAN: f64 = 2.0;
/// The lobe must carry at least this fraction of the map's power (else no occlusion).
pub const MIN_LOBE_FRACTION: f64 = 0.05;
/// Widest lobe drawn (degrees of angular diameter; the shadow stage's directional limit).
pub const MAX_DIAMETER_DEG: f64 = 60.0;
/// A remainder region (a sky quadrant or the ground) is drawn when it carries at least this
/// fraction of the map's luminance power.
pub const REST_MIN_FRACTION: f64 = 0.02;

/// The environment's dominant bright region as a directional light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnvLobe {
    /// World direction towards the region (unit): its power-weighted mean direction.
    pub dir: Vec3,
    /// RGB irradiance the region delivers on a surface facing it: Σ L·cos θ·dω over its
    /// cells (θ from the lobe's direction).
    pub irradiance: Vec3,
    /// Angular diameter (radians) of the disk of the region's solid angle.
    pub angular_diameter: f32,
    /// Fraction of the whole map's luminance power in the region.
    pub fraction: f32,
}

/// Which part of the map a lobe stands for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Region {
    /// The dominant bright region (the sun, the bright sky).
    Dominant,
    /// The rest of the upper hemisphere (map frame), quadrant 0..4 by the signs of x and z.
    Sky(u8),
    /// The rest of the lower hemisphere: its map is drawn with every mesh casting, so the
    /// floor a model stands on hides it from below.
    Ground,
}

/// A map cell: RGB power Σ L·dω, solid angle, luminance-weighted direction, centre
/// direction (map frame).
type Cell = (DVec3, f64, DVec3, DVec3);

fn cells(env: &EnvMap) -> Vec<Cell> {
    let (w, h) = (env.width, env.height);
    let (cw, ch) = (w.div_ceil(128).max(1), h.div_ceil(64).max(1));
    let (nx, ny) = (w.div_ceil(cw), h.div_ceil(ch));
    // The texel-centre direction (map frame, `env::uv_to_dir`) is separable: sin/cos of
    // the azimuth per column, of the polar angle per row.
    let cols: Vec<(f64, f64)> = (0..w)
        .map(|i| ((i as f64 + 0.5) / w as f64 - 0.5) * 2.0 * std::f64::consts::PI)
        .map(f64::sin_cos)
        .collect();
    let rows: Vec<Vec<Cell>> = (0..ny)
        .into_par_iter()
        .map(|cy| {
            let zero = (DVec3::ZERO, 0.0, DVec3::ZERO, DVec3::ZERO);
            let mut cells = vec![zero; nx];
            for j in cy * ch..((cy + 1) * ch).min(h) {
                let t0 = std::f64::consts::PI * j as f64 / h as f64;
                let t1 = std::f64::consts::PI * (j + 1) as f64 / h as f64;
                let dw = 2.0 * std::f64::consts::PI / w as f64 * (t0.cos() - t1.cos());
                let (st, ct) = (std::f64::consts::PI * (j as f64 + 0.5) / h as f64).sin_cos();
                for (i, &(sp, cp)) in cols.iter().enumerate() {
                    let c = env.texel(i, j).as_dvec3() * dw;
                    let d = DVec3::new(st * sp, ct, -st * cp);
                    let cell = &mut cells[i / cw];
                    cell.0 += c;
                    cell.1 += dw;
                    cell.2 += d * luminance(c);
                    cell.3 += d * dw;
                }
            }
            cells
        })
        .collect();
    rows.into_iter().flatten().collect()
}

/// The lobe of the cells `pick` selects (None when it carries less than `min_fraction`).
fn gather(
    env: &EnvMap,
    cells: &[Cell],
    total: f64,
    min_fraction: f64,
    pick: impl Fn(&Cell) -> bool,
) -> Option<EnvLobe> {
    let (mut power, mut omega, mut dir) = (DVec3::ZERO, 0.0, DVec3::ZERO);
    for c in cells.iter().filter(|c| pick(c)) {
        power += c.0;
        omega += c.1;
        dir += c.2;
    }
    let fraction = luminance(power) / total;
    let dir = dir.normalize_or_zero();
    if fraction < min_fraction || dir == DVec3::ZERO {
        return None;
    }
    // The irradiance on a surface facing the lobe: Σ L·cos·dω (for a small lobe ≈ Σ L·dω;
    // for a hemisphere-wide one half of it).
    let irradiance: DVec3 = cells
        .iter()
        .filter(|c| pick(c))
        .map(|c| c.0 * c.3.normalize_or_zero().dot(dir).max(0.0))
        .sum();
    let half = (1.0 - omega / (2.0 * std::f64::consts::PI))
        .clamp(-1.0, 1.0)
        .acos();
    let diameter = (2.0 * half).min(MAX_DIAMETER_DEG.to_radians());
    Some(EnvLobe {
        dir: env.to_world(dir.as_vec3()).normalize_or_zero(),
        irradiance: irradiance.as_vec3(),
        angular_diameter: diameter as f32,
        fraction: fraction as f32,
    })
}

/// The map's lobes: the dominant bright region, if it has one (see the module doc), and
/// with `rest` the remainder split into the four sky quadrants and the ground. Empty for a
/// uniform map or one without a dominant region.
pub fn extract_all(env: &EnvMap, rest: bool) -> Vec<(EnvLobe, Region)> {
    if env.is_uniform() || env.width < 2 || env.height < 2 {
        return Vec::new();
    }
    let cells = cells(env);
    let total: f64 = cells.iter().map(|c| luminance(c.0)).sum();
    if !(total.is_finite() && total > 0.0) {
        return Vec::new();
    }
    let mean = total / (4.0 * std::f64::consts::PI);
    let lum_of = |c: &Cell| luminance(c.0) / c.1.max(1e-30);
    let (peak_i, peak) = cells
        .iter()
        .enumerate()
        .map(|(i, c)| (i, lum_of(c)))
        .fold((0, -1.0), |a, b| if b.1 > a.1 { b } else { a });
    let peak_dir = cells[peak_i].2.normalize_or_zero();
    let threshold = (LOBE_REL * peak).max(LOBE_OVER_MEAN * mean);
    if peak < threshold || peak_dir == DVec3::ZERO {
        return Vec::new();
    }
    let cos_cone = LOBE_CONE_DEG.to_radians().cos();
    let in_lobe =
        |c: &Cell| c.2.normalize_or_zero().dot(peak_dir) >= cos_cone && lum_of(c) >= threshold;
    let Some(dominant) = gather(env, &cells, total, MIN_LOBE_FRACTION, in_lobe) else {
        return Vec::new();
    };
    let mut out = vec![(dominant, Region::Dominant)];
    if rest {
        for q in 0..4u8 {
            let pick = |c: &Cell| {
                !in_lobe(c)
                    && c.3.y >= 0.0
                    && u8::from(c.3.x >= 0.0) + 2 * u8::from(c.3.z >= 0.0) == q
            };
            if let Some(l) = gather(env, &cells, total, REST_MIN_FRACTION, pick) {
                out.push((l, Region::Sky(q)));
            }
        }
        let pick = |c: &Cell| !in_lobe(c) && c.3.y < 0.0;
        if let Some(l) = gather(env, &cells, total, REST_MIN_FRACTION, pick) {
            out.push((l, Region::Ground));
        }
    }
    out
}

/// The map's dominant bright region, if it has one (see the module doc).
pub fn extract(env: &EnvMap) -> Option<EnvLobe> {
    extract_all(env, false).first().map(|l| l.0)
}

/// Counters of the occlusion stage (for the stage report).
#[derive(Clone, Copy, Debug, Default)]
pub struct OcclusionCounters {
    /// Frames that drew the lobe's map (1 per frame when on).
    pub lobes: u64,
    /// Texels of the lobe's map.
    pub texels: u64,
    /// Frames skipped: occlusion off, no image light, or no dominant region in the map.
    pub skipped: u64,
}

/// One lobe as drawn: its light index in one of the occlusion's shadow sets.
struct Drawn {
    lobe: EnvLobe,
    set: usize,
    li: usize,
    /// tan² of the lobe's angular radius: added to α² of the subtracted lobe's BRDF.
    widen: f32,
}

/// What the shader needs to occlude the image light in a frame.
pub struct Occlusion {
    /// The lobes drawn (the dominant region first).
    pub lobes: Vec<(EnvLobe, Region)>,
    drawn: Vec<Drawn>,
    /// The lobes' maps: the dominant lobe's, the sky quadrants' (casters as the scene
    /// says), the ground's (every mesh casts).
    sets: Vec<Shadows>,
}

/// The lobe as a directional light casting soft shadows.
pub fn lobe_light(lobe: &EnvLobe) -> Light {
    Light {
        kind: LightKind::Directional {
            direction: -lobe.dir,
        },
        radiance: lobe.irradiance,
        cast_shadows: true,
        size: lobe.angular_diameter,
    }
}

/// Whether the remainder of the map (sky quadrants, ground) is drawn as well as the
/// dominant region (the measured default, see the module doc).
pub const REST: bool = true;

/// The frame's occlusion, or None when it is skipped (occlusion or shadows off, no image
/// lighting, no dominant region, nothing casts).
pub fn prepare(scene: &Scene, env: Option<&EnvMap>, width: u32, height: u32) -> Option<Occlusion> {
    prepare_with(scene, env, width, height, REST)
}

/// [`prepare`] with the remainder lobes chosen (`rest`).
pub fn prepare_with(
    scene: &Scene,
    env: Option<&EnvMap>,
    width: u32,
    height: u32,
    rest: bool,
) -> Option<Occlusion> {
    if !(scene.occlusion && scene.shadows && scene.environment.lighting) {
        return None;
    }
    let lobes = extract_all(env?, rest);
    if lobes.is_empty() {
        return None;
    }
    let mut sets = Vec::new();
    let mut drawn = Vec::new();
    // A scene holding only the lobes' lights: the shadow stage fits and draws their maps
    // like any directional light's (the clone copies the mesh list; meshes share their
    // vertex data).
    // Three sets: the dominant lobe at the frame's map size; the sky quadrants and the
    // ground, wide and soft, at a quarter of it (the shadow stage's density of a quarter
    // frame: texels 4× coarser), every map at least 512 texels: the frame-size rule's
    // floor, which the FLIP figures of the module doc were measured with (at 320×180
    // every map was 512), and which keeps a contact point's ground lobe (0.08 above the
    // floor, tests/occlusion.rs) out of the depth bias of a small image's maps. The
    // ground's casters are every mesh.
    for group in 0..3u8 {
        let of = |r: Region| match r {
            Region::Dominant => 0,
            Region::Sky(_) => 1,
            Region::Ground => 2,
        };
        let mine: Vec<&(EnvLobe, Region)> = lobes.iter().filter(|l| of(l.1) == group).collect();
        if mine.is_empty() {
            continue;
        }
        let mut only = Scene {
            lights: mine.iter().map(|l| lobe_light(&l.0)).collect(),
            shadows: true,
            ..scene.clone()
        };
        if group == 2 {
            for m in &mut only.meshes {
                m.cast_shadows.0 = true;
            }
        }
        let (w, h) = if group == 0 {
            (width, height)
        } else {
            (width.div_ceil(4), height.div_ceil(4))
        };
        let Some(shadows) = crate::shadow::prepare_min(&only, w, h, 512) else {
            continue;
        };
        for (li, l) in mine.iter().enumerate() {
            if shadows.lights.get(li).is_some_and(|s| s.is_some()) {
                let t = (0.5 * l.0.angular_diameter).tan();
                drawn.push(Drawn {
                    lobe: l.0,
                    set: sets.len(),
                    li,
                    widen: t * t,
                });
            }
        }
        sets.push(shadows);
    }
    if drawn.is_empty() {
        return None;
    }
    Some(Occlusion { lobes, drawn, sets })
}

impl Occlusion {
    /// Texels of the lobes' maps.
    pub fn texels(&self) -> u64 {
        self.sets.iter().map(|s| s.counters.texels).sum()
    }

    /// The image light `e` (already shaded, unoccluded) at 8 points with the lobes' blocked
    /// parts removed: e − Σ (1 − V)·f(l)·E_lobe, clamped at 0, where V is a lobe's shadow
    /// visibility and f the BRDF with α² widened by tan²(½ angular diameter). Lanes that
    /// no lobe's shadow reaches return `e`.
    #[inline]
    #[allow(clippy::too_many_arguments)]
    pub fn occluded8(
        &self,
        e: V3x8,
        p: &BrdfParams8,
        surf: &Surface8,
        pos: V3x8,
        x: u32,
        y: u32,
    ) -> V3x8 {
        let mut lost = V3x8::zero();
        let mut any = false;
        for d in &self.drawn {
            let l = V3x8::splat(d.lobe.dir);
            let facing = surf.n.dot(l).simd_gt(F8::ZERO);
            if facing.to_bitmask() == 0 {
                continue;
            }
            let vis = self.sets[d.set].visibility8(d.li, pos, surf.n, l, x, y);
            let blocked = (F8::ONE - vis).max(F8::ZERO);
            if blocked.simd_gt(F8::ZERO).to_bitmask() == 0 {
                continue;
            }
            let alpha = (p.alpha * p.alpha + splat(d.widen)).sqrt().min(F8::ONE);
            let wide = BrdfParams8 {
                alpha,
                roughness: alpha.sqrt(),
                ..*p
            };
            let ws = Surface8::new(surf.n, surf.v, &wide, surf.geometry);
            let f = eval_cos8(&wide, &ws, l);
            lost += f.hadamard(V3x8::splat(d.lobe.irradiance)) * blocked;
            any = true;
        }
        if !any {
            return e;
        }
        let out = e - lost;
        V3x8::new(
            out.x.max(F8::ZERO),
            out.y.max(F8::ZERO),
            out.z.max(F8::ZERO),
        )
    }

    /// Scalar twin of [`Self::occluded8`] for one point (normal `n`, view `v`) at pixel
    /// (x, y).
    #[allow(clippy::too_many_arguments)]
    pub fn occluded(
        &self,
        e: Vec3,
        p: &BrdfParams,
        n: Vec3,
        v: Vec3,
        geometry: Geometry,
        pos: Vec3,
        x: u32,
        y: u32,
    ) -> Vec3 {
        let mut lost = Vec3::ZERO;
        let mut any = false;
        for d in &self.drawn {
            let l = d.lobe.dir;
            if n.dot(l) <= 0.0 {
                continue;
            }
            let blocked = (1.0 - self.sets[d.set].visibility(d.li, pos, n, l, x, y)).max(0.0);
            if blocked <= 0.0 {
                continue;
            }
            let alpha = (p.alpha * p.alpha + d.widen).sqrt().min(1.0);
            let wide = BrdfParams {
                alpha,
                roughness: alpha.sqrt(),
                ..*p
            };
            lost +=
                eval_cos(&wide, n, v, l, geometry, KMode::Punctual) * d.lobe.irradiance * blocked;
            any = true;
        }
        if !any {
            return e;
        }
        (e - lost).max(Vec3::ZERO)
    }
}
