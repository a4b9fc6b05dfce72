//! Tiled light culling: which punctual lights can reach the visible surface of a tile.
//!
//! Takes: the lights and a tile's world-space bounding box of visible points (from the
//! tile's pixel rectangle and the depth range its visibility buffer holds). Produces: the
//! indices of the lights whose range sphere touches that box, in scene order. Lights
//! without a range (0: unlimited) and directional lights are always kept.
//!
//! Exact, not approximate: a culled light's smooth range window is exactly 0 at every
//! point of the box, so it would add +0.0 to every pixel; skipping it changes no bit.

use crate::scene::{Light, LightKind};
use glam::Vec3;

/// Squared distance from `p` to the box [lo, hi].
#[inline]
fn dist2_to_box(p: Vec3, lo: Vec3, hi: Vec3) -> f32 {
    let d = (lo - p).max(Vec3::ZERO).max(p - hi);
    d.length_squared()
}

/// Fill `out` with the lights that may light a point of the box [lo, hi].
pub fn cull(lights: &[Light], lo: Vec3, hi: Vec3, out: &mut Vec<u16>) {
    out.clear();
    for (i, l) in lights.iter().enumerate() {
        let keep = match l.kind {
            LightKind::Directional { .. } => true,
            LightKind::Point { position, range }
            | LightKind::Spot {
                position, range, ..
            } => range <= 0.0 || dist2_to_box(position, lo, hi) < range * range,
        };
        if keep {
            out.push(i as u16);
        }
    }
}

/// All lights (culling switched off).
pub fn all(lights: &[Light], out: &mut Vec<u16>) {
    out.clear();
    out.extend((0..lights.len()).map(|i| i as u16));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_lights_whose_range_reaches_the_box() {
        let p = |x: f32, range: f32| Light {
            kind: LightKind::Point {
                position: Vec3::new(x, 0.0, 0.0),
                range,
            },
            radiance: Vec3::ONE,
            cast_shadows: true,
            size: 0.0,
        };
        let lights = [
            p(0.5, 0.1),
            p(3.0, 1.0),
            p(3.0, 2.5),
            p(100.0, 0.0),
            Light {
                kind: LightKind::Directional {
                    direction: -Vec3::Y,
                },
                radiance: Vec3::ONE,
                cast_shadows: true,
                size: 0.0,
            },
        ];
        let mut out = Vec::new();
        cull(&lights, Vec3::ZERO, Vec3::ONE, &mut out);
        assert_eq!(out, vec![0, 2, 3, 4]);
    }
}
