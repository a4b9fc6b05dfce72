//! Vertex transform: object space → clip space, plus world-space positions and normals.
//!
//! Takes: the scene's meshes and the camera's view-projection. Produces: one [`Vertices`]
//! per mesh (SoA-friendly `Vec`s), computed in parallel over vertex chunks with rayon.
//! Meshes whose bounding box is entirely outside the view frustum are skipped before any
//! vertex work ([`frustum_culls`]); their triangles are then never set up.
//!
//! Buffers come from the last frame's [`Vertices`] (handed back by its drop): fresh
//! zeroed pages per frame were a measured share of the 10⁶-triangle frame's page faults
//! (docs/performance.md, "Front end"). World positions are not computed: nothing
//! downstream reads them (the shader rebuilds positions from depth).

use crate::scene::Mesh;
use glam::{Mat4, Vec3, Vec4};
use rayon::prelude::*;

/// Transformed vertices of one mesh.
#[derive(Default)]
pub struct Vertices {
    pub clip: Vec<Vec4>,
    /// World-space positions: empty from [`transform_mesh`] (no stage reads them); kept
    /// for callers that build vertices by hand.
    pub world: Vec<Vec3>,
    pub normal: Vec<Vec3>,
    /// World-space tangents (xyz unit, bitangent sign in w) when the mesh has tangents,
    /// else empty. Tangents transform as vectors (the model matrix), not as normals.
    pub tangent: Vec<Vec4>,
}

const CHUNK: usize = 4096;

/// Clip-position and normal buffers of dropped [`Vertices`], for the next frame.
static POOL: std::sync::Mutex<Vec<(Vec<Vec4>, Vec<Vec3>)>> = std::sync::Mutex::new(Vec::new());

/// Buffers kept at most (a frame's meshes beyond this allocate afresh).
const POOL_MAX: usize = 1024;

impl Drop for Vertices {
    fn drop(&mut self) {
        if self.clip.capacity() == 0 {
            return;
        }
        if let Ok(mut p) = POOL.lock()
            && p.len() < POOL_MAX
        {
            p.push((
                std::mem::take(&mut self.clip),
                std::mem::take(&mut self.normal),
            ));
        }
    }
}

/// A clip and a normal buffer from [`POOL`] (stale contents), or two empty ones.
fn pooled() -> (Vec<Vec4>, Vec<Vec3>) {
    POOL.lock()
        .ok()
        .and_then(|mut p| p.pop())
        .unwrap_or_default()
}

/// Transform one mesh's vertices.
pub fn transform_mesh(mesh: &Mesh, view_proj: Mat4) -> Vertices {
    let model = mesh.transform;
    let mvp = view_proj * model;
    let nm = mesh.normal_matrix();
    let n = mesh.positions.len();
    let (mut clip, mut normal) = pooled();
    // Every slot is overwritten below: the resize only fills a grown tail.
    clip.resize(n, Vec4::ZERO);
    normal.resize(n, Vec3::ZERO);
    let mut out = Vertices {
        clip,
        world: Vec::new(),
        normal,
        tangent: Vec::new(),
    };
    out.clip
        .par_chunks_mut(CHUNK)
        .zip(out.normal.par_chunks_mut(CHUNK))
        .enumerate()
        .for_each(|(c, (clip, normal))| {
            let base = c * CHUNK;
            for i in 0..clip.len() {
                clip[i] = mvp * mesh.positions[base + i].extend(1.0);
                normal[i] = (nm * mesh.normals[base + i]).normalize_or_zero();
            }
        });
    if mesh.tangents.len() == n {
        let m3 = glam::Mat3::from_mat4(model);
        out.tangent = mesh
            .tangents
            .par_iter()
            .map(|t| (m3 * t.truncate()).normalize_or_zero().extend(t.w))
            .collect();
    }
    out
}

/// [`transform_mesh`] for a depth-only pass (the shadow maps): clip positions only, the
/// same values bit for bit; `normal`, `world` and `tangent` are left empty.
pub fn transform_clip(mesh: &Mesh, view_proj: Mat4) -> Vertices {
    let mvp = view_proj * mesh.transform;
    let n = mesh.positions.len();
    let (mut clip, mut normal) = pooled();
    clip.resize(n, Vec4::ZERO);
    normal.clear();
    clip.par_chunks_mut(CHUNK)
        .enumerate()
        .for_each(|(c, clip)| {
            let base = c * CHUNK;
            for (o, p) in clip.iter_mut().zip(&mesh.positions[base..]) {
                *o = mvp * p.extend(1.0);
            }
        });
    Vertices {
        clip,
        world: Vec::new(),
        normal,
        tangent: Vec::new(),
    }
}

/// True when the mesh's world bounding box lies entirely outside one of the frustum's
/// side or near planes (all 8 corners fail the same clip-space test).
pub fn frustum_culls(mesh: &Mesh, view_proj: Mat4) -> bool {
    let (lo, hi) = mesh.bounds();
    if !(lo.is_finite() && hi.is_finite()) {
        return false;
    }
    let mvp = view_proj * mesh.transform;
    let corners: [Vec4; 8] = std::array::from_fn(|i| {
        let p = Vec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        );
        mvp * p.extend(1.0)
    });
    let out = |f: &dyn Fn(Vec4) -> bool| corners.iter().all(|c| f(*c));
    out(&|c| c.x > c.w)
        || out(&|c| c.x < -c.w)
        || out(&|c| c.y > c.w)
        || out(&|c| c.y < -c.w)
        || out(&|c| c.z > c.w)
}
