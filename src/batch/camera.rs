//! Camera moves of a batch: the turntable orbit and the keyframed path.
//!
//! Takes: the scene's camera (or the camera that frames its model) and a move read from the
//! job file. Produces: the [`Camera`] of each frame. Everything here is a pure function of
//! its inputs, computed in f64 and rounded once to f32, so that a frame's camera is the same
//! in every process and on every shard.
//!
//! Orbit: the eye turns about the vertical (+Y) line through the target, counter-clockwise
//! seen from above (the same sense as an environment's `rotation_y`), keeping its height and
//! distance; frame k of n is at `start + degrees · k / n`, so a 360° orbit loops without
//! repeating its first frame. Angle 0 returns the camera unchanged, bit for bit (the first
//! frame of a turntable is the still image).
//!
//! Path: keyframes (frame, eye, target, optional fov and up). Eye and target follow a cubic
//! Hermite spline with Catmull-Rom tangents over the key times (`smooth`, default: passes
//! through every key, C¹, no pause at keys) or straight segments (`linear`); fov and up are
//! always linear (a spline could overshoot a fov out of (0°, 180°)). Frames before the first
//! key or after the last hold it.

use crate::scene::Camera;
use glam::{DVec3, Vec3};

/// How a path moves between its keys.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Interpolation {
    Smooth,
    Linear,
}

/// One key of a camera path.
#[derive(Clone, Debug, PartialEq)]
pub struct Key {
    pub frame: u32,
    pub eye: Vec3,
    pub target: Vec3,
    /// Vertical field of view in degrees; `None`: the scene camera's.
    pub fov: Option<f32>,
    pub up: Vec3,
}

/// The interpolated camera of a path at one frame (the near plane and, without fovs in the
/// keys, the fov come from the scene camera when the frame is rendered).
#[derive(Clone, Debug, PartialEq)]
pub struct PathPoint {
    pub eye: Vec3,
    pub target: Vec3,
    pub up: Vec3,
    pub fov: Option<f32>,
}

impl PathPoint {
    /// The camera for a scene whose own camera is `base`.
    pub fn camera(&self, base: &Camera) -> Camera {
        Camera {
            eye: self.eye,
            target: self.target,
            up: self.up,
            fov_y: self.fov.unwrap_or(base.fov_y),
            near: base.near,
        }
    }
}

/// `base` turned by `degrees` about the vertical line through its target.
pub fn orbit(base: &Camera, degrees: f64) -> Camera {
    if degrees == 0.0 {
        return base.clone();
    }
    let (s, c) = degrees.to_radians().sin_cos();
    // Counter-clockwise seen from above (looking down −Y): +X turns towards −Z.
    let turn = |v: DVec3| DVec3::new(c * v.x + s * v.z, v.y, -s * v.x + c * v.z);
    let target = base.target.as_dvec3();
    let eye = target + turn(base.eye.as_dvec3() - target);
    Camera {
        eye: eye.as_vec3(),
        up: turn(base.up.as_dvec3()).as_vec3(),
        ..base.clone()
    }
}

/// The angle of frame `k` of an `n`-frame orbit, degrees.
pub fn orbit_angle(start: f64, degrees: f64, k: u32, n: u32) -> f64 {
    start + degrees * k as f64 / n as f64
}

/// The path's camera at `frame`. `keys` is non-empty and sorted by strictly increasing
/// frame (the job file's parser checks both).
pub fn path_point(keys: &[Key], interp: Interpolation, frame: u32) -> PathPoint {
    let first = &keys[0];
    let last = &keys[keys.len() - 1];
    let at_key = |k: &Key| PathPoint {
        eye: k.eye,
        target: k.target,
        up: k.up,
        fov: k.fov,
    };
    if frame <= first.frame {
        return at_key(first);
    }
    if frame >= last.frame {
        return at_key(last);
    }
    // The segment [i, i+1] holding the frame (keys.len() ≥ 2 here).
    let i = keys.partition_point(|k| k.frame <= frame) - 1;
    let (a, b) = (&keys[i], &keys[i + 1]);
    if frame == a.frame {
        return at_key(a);
    }
    let t = |k: &Key| k.frame as f64;
    let dt = t(b) - t(a);
    let u = (frame as f64 - t(a)) / dt;
    let lerp = |p: Vec3, q: Vec3| (p.as_dvec3() + (q.as_dvec3() - p.as_dvec3()) * u).as_vec3();
    let spline = |get: fn(&Key) -> Vec3| -> Vec3 {
        let p = |j: usize| get(&keys[j]).as_dvec3();
        // Catmull-Rom tangent (per frame) at key j, one-sided at the ends.
        let tangent = |j: usize| {
            let (lo, hi) = (j.saturating_sub(1), (j + 1).min(keys.len() - 1));
            (p(hi) - p(lo)) / (t(&keys[hi]) - t(&keys[lo]))
        };
        let (u2, u3) = (u * u, u * u * u);
        let h00 = 2.0 * u3 - 3.0 * u2 + 1.0;
        let h10 = u3 - 2.0 * u2 + u;
        let h01 = -2.0 * u3 + 3.0 * u2;
        let h11 = u3 - u2;
        (p(i) * h00 + tangent(i) * (h10 * dt) + p(i + 1) * h01 + tangent(i + 1) * (h11 * dt))
            .as_vec3()
    };
    let (eye, target) = match interp {
        Interpolation::Linear => (lerp(a.eye, b.eye), lerp(a.target, b.target)),
        Interpolation::Smooth => (spline(|k| k.eye), spline(|k| k.target)),
    };
    let fov = match (a.fov, b.fov) {
        (Some(fa), Some(fb)) => Some((fa as f64 + (fb as f64 - fa as f64) * u) as f32),
        _ => None,
    };
    PathPoint {
        eye,
        target,
        up: lerp(a.up, b.up),
        fov,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Camera {
        Camera {
            eye: Vec3::new(0.3, 1.0, 4.0),
            target: Vec3::new(0.1, 0.2, -0.3),
            up: Vec3::Y,
            fov_y: 40.0,
            near: 0.05,
        }
    }

    #[test]
    fn orbit_keeps_height_and_distance_and_turns_counter_clockwise() {
        let c = cam();
        assert_eq!(orbit(&c, 0.0), c, "angle 0 is the camera itself");
        let q = orbit(&c, 90.0);
        let (d0, d1) = (c.eye - c.target, q.eye - q.target);
        assert!((d0.length() - d1.length()).abs() < 1e-5);
        assert_eq!(q.eye.y, c.eye.y);
        // Counter-clockwise from above by 90°: +Z turns to +X, +X to −Z.
        let want = Vec3::new(d0.z, d0.y, -d0.x);
        assert!((d1 - want).length() < 1e-5, "{d1} vs {want}");
        let full = orbit(&c, 360.0);
        assert!((full.eye - c.eye).length() < 1e-5);
    }

    fn key(frame: u32, x: f32, fov: f32) -> Key {
        Key {
            frame,
            eye: Vec3::new(x, 1.0, 5.0),
            target: Vec3::ZERO,
            fov: Some(fov),
            up: Vec3::Y,
        }
    }

    #[test]
    fn path_passes_through_keys_and_holds_outside() {
        let keys = [key(2, 0.0, 30.0), key(6, 4.0, 50.0), key(10, 0.0, 30.0)];
        for interp in [Interpolation::Smooth, Interpolation::Linear] {
            for k in &keys {
                let p = path_point(&keys, interp, k.frame);
                assert_eq!((p.eye, p.fov), (k.eye, k.fov));
            }
            assert_eq!(path_point(&keys, interp, 0).eye, keys[0].eye);
            assert_eq!(path_point(&keys, interp, 99).eye, keys[2].eye);
            let mid = path_point(&keys, interp, 4);
            assert_eq!(mid.fov, Some(40.0), "fov is linear");
        }
        assert_eq!(
            path_point(&keys, Interpolation::Linear, 4).eye.x,
            2.0,
            "linear halfway"
        );
        // Hermite by hand at frame 5 (u = 3/4 of [2, 6], dt = 4): tangents 1 (one-sided,
        // (4 − 0)/(6 − 2)) and 0 ((0 − 0)/(10 − 2)); x = h10·4·1 + h01·4 = 0.1875 + 3.375.
        let x = path_point(&keys, Interpolation::Smooth, 5).eye.x;
        assert!((x - 3.5625).abs() < 1e-6, "{x}");
    }
}
