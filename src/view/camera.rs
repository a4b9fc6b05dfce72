//! The viewer's orbit camera: pure logic, no window.
//!
//! Takes: the scene's [`Camera`] and mouse deltas (orbit angles, zoom steps, pan pixels).
//! Produces: a new eye and target for the same camera (fov, near and up unchanged).
//!
//! Why spherical coordinates about the target: orbiting changes only two angles, so the
//! distance to the target is kept exactly by construction; zoom scales the distance and is
//! clamped above a small positive floor, so the eye never reaches or passes the target;
//! pan moves eye and target by the same vector. The polar angle stays 1° away from the up
//! axis, so the view direction is never parallel to `up` (which `Camera::validate` refuses).

use crate::scene::Camera;
use glam::Vec3;

/// How far the elevation may go towards the poles: ±89°.
const MAX_PITCH: f32 = 89.0 * std::f32::consts::PI / 180.0;

/// Each wheel step multiplies the distance by this (in) or its inverse (out).
pub const ZOOM_STEP: f32 = 0.9;

/// An orbit about `target`: `eye = target + distance · dir(yaw, pitch)` in the frame of the
/// world `up` axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Orbit {
    pub target: Vec3,
    pub distance: f32,
    /// Azimuth about `up`, radians.
    pub yaw: f32,
    /// Elevation above the plane normal to `up`, radians, in [-MAX_PITCH, MAX_PITCH].
    pub pitch: f32,
    /// Smallest distance zoom may reach (a fraction of the starting distance, at least
    /// the near plane).
    pub min_distance: f32,
    up: Vec3,
    /// Two unit vectors completing `up` to a right-handed frame: yaw 0 points along `e0`.
    e0: Vec3,
    e1: Vec3,
}

impl Orbit {
    /// Start from the scene's camera: the same eye, target and up.
    pub fn from_camera(cam: &Camera) -> Self {
        let up = cam.up.normalize();
        let offset = cam.eye - cam.target;
        let distance = offset.length();
        let dir = offset / distance;
        // e0: the offset's direction projected on the plane normal to up (or any vector of
        // that plane when the camera looks straight along up).
        let flat = dir - up * dir.dot(up);
        let e0 = if flat.length() > 1e-6 {
            flat.normalize()
        } else {
            up.any_orthonormal_vector()
        };
        let e1 = up.cross(e0);
        let pitch = dir
            .dot(up)
            .clamp(-1.0, 1.0)
            .asin()
            .clamp(-MAX_PITCH, MAX_PITCH);
        Self {
            target: cam.target,
            distance,
            yaw: 0.0,
            pitch,
            min_distance: (distance * 1e-3).max(cam.near),
            up,
            e0,
            e1,
        }
    }

    /// Unit vector from the target to the eye.
    pub fn direction(&self) -> Vec3 {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        (self.e0 * cy + self.e1 * sy) * cp + self.up * sp
    }

    pub fn eye(&self) -> Vec3 {
        self.target + self.direction() * self.distance
    }

    /// Turn about the target by `d_yaw` (about up) and `d_pitch` (elevation), radians.
    pub fn orbit(&mut self, d_yaw: f32, d_pitch: f32) {
        self.yaw = (self.yaw + d_yaw).rem_euclid(std::f32::consts::TAU);
        self.pitch = (self.pitch + d_pitch).clamp(-MAX_PITCH, MAX_PITCH);
    }

    /// Move towards the target (`steps` > 0) or away from it; each step scales the
    /// distance by [`ZOOM_STEP`]. Never closer than `min_distance`.
    pub fn zoom(&mut self, steps: f32) {
        self.distance = (self.distance * ZOOM_STEP.powf(steps)).max(self.min_distance);
    }

    /// Slide eye and target together in the view plane. `dx`, `dy` are in pixels of an
    /// image `height` pixels tall with vertical field of view `fov_y` (degrees), scaled so
    /// that a point at the target's depth follows the cursor. Screen y grows downwards.
    pub fn pan(&mut self, dx: f32, dy: f32, height: u32, fov_y: f32) {
        let forward = -self.direction();
        let right = forward.cross(self.up).normalize();
        let cam_up = right.cross(forward);
        let world_per_px =
            2.0 * self.distance * (fov_y.to_radians() * 0.5).tan() / height.max(1) as f32;
        self.target += (-right * dx + cam_up * dy) * world_per_px;
    }

    /// Write eye and target into `cam` (fov, near and up untouched).
    pub fn apply(&self, cam: &mut Camera) {
        cam.eye = self.eye();
        cam.target = self.target;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> Camera {
        Camera {
            eye: Vec3::new(1.0, 2.0, 5.0),
            target: Vec3::new(0.5, 0.0, -1.0),
            up: Vec3::Y,
            fov_y: 45.0,
            near: 0.05,
        }
    }

    #[test]
    fn starts_at_the_scene_camera() {
        let cam = camera();
        let o = Orbit::from_camera(&cam);
        assert!((o.eye() - cam.eye).length() < 1e-5, "{:?}", o.eye());
        assert_eq!(o.target, cam.target);
    }

    #[test]
    fn orbiting_keeps_the_distance_to_the_target() {
        let cam = camera();
        let mut o = Orbit::from_camera(&cam);
        let d0 = (cam.eye - cam.target).length();
        for i in 0..200 {
            o.orbit(0.37 * i as f32, if i % 2 == 0 { 0.9 } else { -1.3 });
            let d = (o.eye() - o.target).length();
            assert!((d - d0).abs() < 1e-4 * d0, "step {i}: {d} vs {d0}");
            let mut c = cam.clone();
            o.apply(&mut c);
            c.validate()
                .expect("the orbited camera stays valid (never looks along up)");
        }
    }

    #[test]
    fn zoom_never_passes_the_target() {
        let cam = camera();
        let mut o = Orbit::from_camera(&cam);
        let side = (cam.eye - cam.target).normalize();
        for _ in 0..10_000 {
            o.zoom(3.0);
            let off = o.eye() - o.target;
            assert!(off.length() >= o.min_distance * 0.999);
            assert!(off.dot(side) > 0.0, "the eye crossed the target");
        }
        let mut c = cam.clone();
        o.apply(&mut c);
        c.validate().expect("fully zoomed-in camera stays valid");
        // And zooming out comes back.
        let near = o.distance;
        o.zoom(-5.0);
        assert!(o.distance > near * 1.6);
    }

    #[test]
    fn pan_moves_eye_and_target_together() {
        let cam = camera();
        let mut o = Orbit::from_camera(&cam);
        let (eye0, t0) = (o.eye(), o.target);
        o.pan(40.0, -25.0, 540, cam.fov_y);
        let (eye1, t1) = (o.eye(), o.target);
        let moved = t1 - t0;
        assert!(moved.length() > 1e-3, "pan did not move");
        assert!(((eye1 - eye0) - moved).length() < 1e-5);
        // The move lies in the view plane (no dolly).
        let forward = (t0 - eye0).normalize();
        assert!(moved.dot(forward).abs() < 1e-5);
        // A drag of the full image height at the target's depth moves by the height of
        // the view frustum there.
        let mut o2 = Orbit::from_camera(&cam);
        o2.pan(0.0, 540.0, 540, cam.fov_y);
        let frustum_h = 2.0 * o2.distance * (cam.fov_y.to_radians() / 2.0).tan();
        assert!(((o2.target - t0).length() - frustum_h).abs() < 1e-4 * frustum_h);
    }
}
