//! The CPU's shadow maps on the device: what `pbr.wgsl`'s `shadow_visibility` reads.
//!
//! Takes: the [`Scene`] and the frame size. Produces: three storage buffers (group 0,
//! bindings 10–12): one [`SHADOW_LIGHT_WORDS`]-word row per scene light (its first map, how
//! many: 0 none, 1, or 6 cube faces, its softness and the cube's centre), one
//! [`SHADOW_MAP_WORDS`]-word row per map (rows 0, 1 and 3 of its view-projection, origin,
//! axis, texel size, near plane, size, projection, where its depth starts), and one f32
//! array: the filter's kernel (the 16 Poisson taps, the 16 rotations, the biases and
//! radii — [`SHADOW_KERNEL_WORDS`] words) followed by every map's depth, row-major as
//! [`ShadowMap::depth`] holds it.
//!
//! Why the CPU's maps: they are drawn by [`crate::shadow::prepare`] with the project's own
//! rasterizer, so the two renderers look up the same texels and the agreement test measures
//! the lookup and the filter (a port of [`crate::shadow::filter::visibility`], the scalar
//! twin), not two depth rasterizers. The kernel travels in the buffer instead of WGSL
//! constants, so the taps, rotations and biases are the CPU's by construction. The
//! coarse-block early-out is not ported: it is exact (the taps it skips would all pass),
//! so the GPU reads the taps and gets the same answer.

use crate::scene::Scene;
use crate::shadow::filter::{
    CONST_BIAS, MAX_FILTER, NORMAL_OFFSET, PCF_RADIUS, POISSON, ROTATIONS, SLOPE_BIAS, Soft,
};
use crate::shadow::map::{Projection, ShadowMap};
use crate::shadow::{Shadows, prepare};

/// Words per light row (pbr.wgsl's `ShadowLight`): first map, map count, softness kind,
/// softness, then the cube centre (a `vec4`).
pub(super) const SHADOW_LIGHT_WORDS: usize = 8;
/// Words per map row (`ShadowMapRow`): six `vec4`s.
pub(super) const SHADOW_MAP_WORDS: usize = 24;
/// Words of the kernel at the start of the data buffer: 16 taps and 16 rotations (xy
/// each), then normal offset, constant bias, slope bias, PCF radius, largest radius.
pub(super) const SHADOW_KERNEL_WORDS: usize = 2 * 16 + 2 * 16 + 8;

/// The three buffers, as host words.
pub(super) struct ShadowWords {
    pub lights: Vec<u32>,
    pub maps: Vec<u32>,
    pub data: Vec<f32>,
    /// Maps packed (0: no light casts, or shadows are off).
    pub map_count: u32,
}

/// Pack `shadows` (None: every light unshadowed) for `light_count` lights.
pub(super) fn shadow_words(shadows: Option<&Shadows>, light_count: usize) -> ShadowWords {
    let mut data: Vec<f32> = Vec::new();
    data.extend(POISSON.iter().flatten());
    data.extend(ROTATIONS.iter().flatten());
    data.extend([
        NORMAL_OFFSET,
        CONST_BIAS,
        SLOPE_BIAS,
        PCF_RADIUS,
        MAX_FILTER,
        0.0,
        0.0,
        0.0,
    ]);
    debug_assert_eq!(data.len(), SHADOW_KERNEL_WORDS);
    let mut lights = Vec::with_capacity(light_count.max(1) * SHADOW_LIGHT_WORDS);
    let mut maps = Vec::new();
    let mut map_count = 0u32;
    for li in 0..light_count {
        let s = shadows
            .and_then(|s| s.lights.get(li))
            .and_then(Option::as_ref);
        let Some(s) = s else {
            lights.extend([0u32; SHADOW_LIGHT_WORDS]);
            continue;
        };
        let (kind, soft) = match s.soft {
            Soft::Hard => (0u32, 0.0f32),
            Soft::Radius(r) => (1, r),
            Soft::Angle(t) => (2, t),
        };
        let c = s.cube_at.unwrap_or_default();
        lights.extend([map_count, s.maps.len() as u32, kind, soft.to_bits()]);
        lights.extend([c.x, c.y, c.z, 0.0].map(f32::to_bits));
        for m in &s.maps {
            push_map(&mut maps, &mut data, m);
            map_count += 1;
        }
    }
    if lights.is_empty() {
        lights.resize(SHADOW_LIGHT_WORDS, 0);
    }
    if maps.is_empty() {
        maps.resize(SHADOW_MAP_WORDS, 0);
    }
    ShadowWords {
        lights,
        maps,
        data,
        map_count,
    }
}

fn push_map(maps: &mut Vec<u32>, data: &mut Vec<f32>, m: &ShadowMap) {
    let vp = m.view_proj;
    for r in [vp.row(0), vp.row(1), vp.row(3)] {
        maps.extend(r.to_array().map(f32::to_bits));
    }
    let (ortho, near) = match m.projection {
        Projection::Ortho { near, .. } => (1u32, near),
        Projection::Perspective { near } => (0, near),
    };
    let (o, a) = (m.origin, m.axis);
    maps.extend([o.x, o.y, o.z, m.texel].map(f32::to_bits));
    maps.extend([a.x, a.y, a.z, near].map(f32::to_bits));
    maps.extend([m.size, ortho, data.len() as u32, 0]);
    data.extend_from_slice(&m.depth);
}

/// The shadow buffers on the device (uploaded by `Gpu::scene_buffers`).
pub(super) struct ShadowBuffers {
    pub lights: wgpu::Buffer,
    pub maps: wgpu::Buffer,
    pub data: wgpu::Buffer,
    pub map_count: u32,
}

/// The scene's shadow words for a `width × height` frame: the maps [`prepare`] draws on the
/// CPU (none when shadows are off or no light casts).
pub(super) fn scene_shadow_words(scene: &Scene, width: u32, height: u32) -> ShadowWords {
    let shadows = prepare(scene, width, height);
    shadow_words(shadows.as_ref(), scene.lights.len())
}

use super::pack::{SHADER, wgsl_const};
const _: () = assert!(wgsl_const(SHADER, "SHADOW_LIGHT_WORDS") as usize == SHADOW_LIGHT_WORDS);
const _: () = assert!(wgsl_const(SHADER, "SHADOW_MAP_WORDS") as usize == SHADOW_MAP_WORDS);
const _: () = assert!(wgsl_const(SHADER, "SHADOW_KERNEL_WORDS") as usize == SHADOW_KERNEL_WORDS);
const _: () = assert!(wgsl_const(SHADER, "SHADOW_RING") as usize == crate::shadow::filter::RING);
// Both rows are whole vec4s: the storage arrays' strides are the word counts.
const _: () = assert!(SHADOW_LIGHT_WORDS.is_multiple_of(4) && SHADOW_MAP_WORDS.is_multiple_of(4));

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn words_hold_every_map_after_the_kernel() {
        let mut scene = crate::scene::load("shadows").expect("shadows scene");
        scene.shadows = true;
        let s = prepare(&scene, 160, 90).expect("shadows");
        let w = shadow_words(Some(&s), scene.lights.len());
        let maps: Vec<&ShadowMap> = s.lights.iter().flatten().flat_map(|l| &l.maps).collect();
        assert_eq!(w.map_count as usize, maps.len());
        assert_eq!(w.lights.len(), scene.lights.len() * SHADOW_LIGHT_WORDS);
        assert_eq!(w.maps.len(), maps.len() * SHADOW_MAP_WORDS);
        assert_eq!(w.data[0], POISSON[0][0]);
        assert_eq!(w.data[32], ROTATIONS[0][0]);
        for (k, m) in maps.iter().enumerate() {
            let row = &w.maps[k * SHADOW_MAP_WORDS..];
            assert_eq!(row[20], m.size);
            let at = row[22] as usize;
            assert_eq!(&w.data[at..at + m.depth.len()], &m.depth[..]);
        }
        let none = shadow_words(None, 3);
        assert_eq!(none.lights, vec![0; 3 * SHADOW_LIGHT_WORDS]);
        assert_eq!(none.map_count, 0);
    }
}
