//! `--fit`: a camera that keeps the whole model in view.
//!
//! Takes: a scene's camera (the model file's own, or the default one) and its meshes in
//! world placement, and the image aspect. Produces: the same view direction, up vector and
//! field of view, aimed at the centre of the meshes' bounding box and moved back until the
//! box's circumscribed sphere fits both the vertical and the horizontal field of view with
//! a 5 % margin — so every corner of the box, and hence every vertex, projects inside the
//! image. (Which camera a render uses, for the stderr line `camera: …`, is
//! [`super::CameraSource`].)
//!
//! Why the box's sphere and not the vertices' smallest sphere: its corners are then inside
//! the sphere by construction (the guarantee the test checks), and it costs one pass over
//! the vertices; a tighter sphere would frame a few percent closer.

use super::{Camera, Mesh};
use glam::Vec3;

/// Margin on the sphere's radius: the fitted sphere fills at most 1 / 1.05 of the half
/// field of view's sine.
const MARGIN: f32 = 1.05;

/// The world-space bounding box of the meshes' finite vertices; `None` when there are none.
pub fn world_bounds(meshes: &[Mesh]) -> Option<(Vec3, Vec3)> {
    let (lo, hi) = meshes
        .iter()
        .flat_map(|m| {
            m.positions
                .iter()
                .map(|p| m.transform.transform_point3(*p))
                .filter(|p| p.is_finite())
        })
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p), hi.max(p))
        });
    (lo.x <= hi.x).then_some((lo, hi))
}

/// `camera` moved to frame every mesh (see the module doc); `camera` itself when there is
/// no finite vertex. The near plane is 1 % of the new distance (the sphere starts well
/// beyond it: at least 4.7 % of the distance for any field of view below 180°).
pub fn fit_camera(camera: &Camera, meshes: &[Mesh], aspect: f32) -> Camera {
    let Some((lo, hi)) = world_bounds(meshes) else {
        return camera.clone();
    };
    let centre = (lo + hi) * 0.5;
    let radius = ((hi - lo).length() * 0.5).max(1e-3 * centre.length().max(1.0));
    let dir = (camera.target - camera.eye).normalize_or(Vec3::NEG_Z);
    let half_v = (camera.fov_y.to_radians() * 0.5).clamp(1e-4, 0.4999 * std::f32::consts::PI);
    let half_h = (half_v.tan() * aspect.max(1e-4)).atan();
    let half = half_v.min(half_h);
    let distance = MARGIN * radius / half.sin();
    Camera {
        eye: centre - dir * distance,
        target: centre,
        up: camera.up,
        fov_y: camera.fov_y,
        near: 0.01 * distance,
    }
}
