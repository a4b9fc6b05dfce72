//! Tangent frames for normal mapping: MikkTSpace, the convention normal-map bakers use.
//!
//! Takes: a [`Mesh`] with normals and texture coordinates but no tangents. Produces: the same
//! mesh with one tangent per vertex (xyz unit, bitangent sign in w), vertices split where
//! MikkTSpace gives one position different tangents on different faces (UV seams, mirrored
//! halves), so every corner gets exactly the tangent the algorithm computed for it.
//!
//! The generator is `bevy_mikktspace`, a safe port that reproduces the reference C code.
//! glTF's texture v axis points down the image while a normal map's green channel points up
//! it, so the generator is fed (u, 1 − v): the bitangent then points along image-up, which
//! is what the green channel encodes (the same flip Blender's glTF exporter makes).

use super::Mesh;
use glam::{Vec3, Vec4};

struct Corners<'a> {
    mesh: &'a Mesh,
    out: Vec<Option<[f32; 4]>>,
}

impl bevy_mikktspace::Geometry for Corners<'_> {
    fn num_faces(&self) -> usize {
        self.mesh.indices.len()
    }
    fn num_vertices_of_face(&self, _face: usize) -> usize {
        3
    }
    fn position(&self, face: usize, vert: usize) -> [f32; 3] {
        self.mesh.positions[self.mesh.indices[face][vert] as usize].to_array()
    }
    fn normal(&self, face: usize, vert: usize) -> [f32; 3] {
        self.mesh.normals[self.mesh.indices[face][vert] as usize].to_array()
    }
    fn tex_coord(&self, face: usize, vert: usize) -> [f32; 2] {
        let uv = self.mesh.uvs[self.mesh.indices[face][vert] as usize];
        [uv.x, 1.0 - uv.y]
    }
    fn set_tangent(&mut self, ts: Option<bevy_mikktspace::TangentSpace>, face: usize, vert: usize) {
        self.out[face * 3 + vert] = ts.map(|t| t.tangent_encoded());
    }
}

/// Fill `mesh.tangents` (MikkTSpace). Needs normals and uvs; returns false (and leaves the
/// mesh as it was) when the mesh has no uvs or the generator fails.
pub fn generate(mesh: &mut Mesh) -> bool {
    let nv = mesh.positions.len();
    if mesh.uvs.len() != nv || mesh.normals.len() != nv || mesh.indices.is_empty() {
        return false;
    }
    let mut g = Corners {
        mesh,
        out: vec![None; mesh.indices.len() * 3],
    };
    if bevy_mikktspace::generate_tangents(&mut g).is_err() {
        return false;
    }
    let corners = g.out;
    let mut tangents: Vec<Option<Vec4>> = vec![None; nv];
    for (c, t) in corners.into_iter().enumerate() {
        let (face, vert) = (c / 3, c % 3);
        let vi = mesh.indices[face][vert] as usize;
        // A corner the generator left out (degenerate face, no neighbour): any unit
        // tangent perpendicular to the normal; its face has no area to show it on.
        let t = t.map(Vec4::from_array).unwrap_or_else(|| {
            let n = mesh.normals[vi];
            n.any_orthonormal_vector().extend(1.0)
        });
        match tangents[vi] {
            None => tangents[vi] = Some(t),
            Some(old) if old == t => {}
            Some(_) => {
                // Split: this corner needs a copy of the vertex with its own tangent.
                let new = mesh.positions.len();
                mesh.positions.push(mesh.positions[vi]);
                mesh.normals.push(mesh.normals[vi]);
                mesh.uvs.push(mesh.uvs[vi]);
                if let Some(&uv1) = mesh.uvs1.get(vi) {
                    mesh.uvs1.push(uv1);
                }
                if !mesh.colors.is_empty() {
                    mesh.colors.push(mesh.colors[vi]);
                }
                tangents.push(Some(t));
                mesh.indices[face][vert] = new as u32;
            }
        }
    }
    mesh.tangents = tangents
        .into_iter()
        .map(|t| {
            let t = t.unwrap_or(Vec4::new(1.0, 0.0, 0.0, 1.0));
            let xyz = Vec3::new(t.x, t.y, t.z).try_normalize().unwrap_or(Vec3::X);
            xyz.extend(if t.w < 0.0 { -1.0 } else { 1.0 })
        })
        .collect();
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec2;

    /// Two triangles of the z = 0 plane sharing the edge x = 0, the right one with its u
    /// mirrored (a mirrored UV island, as bakers make for symmetric models).
    fn mirrored() -> Mesh {
        Mesh {
            positions: vec![
                Vec3::new(-1.0, -1.0, 0.0),
                Vec3::new(0.0, -1.0, 0.0),
                Vec3::new(0.0, 1.0, 0.0),
                Vec3::new(1.0, -1.0, 0.0),
            ],
            normals: vec![Vec3::Z; 4],
            uvs: vec![
                Vec2::new(0.0, 1.0),
                Vec2::new(1.0, 1.0),
                Vec2::new(1.0, 0.0),
                Vec2::new(0.0, 1.0),
            ],
            indices: vec![[0, 1, 2], [1, 3, 2]],
            ..Default::default()
        }
    }

    #[test]
    fn tangents_follow_u_and_mirrored_islands_split_shared_vertices() {
        let mut m = mirrored();
        assert!(generate(&mut m));
        assert_eq!(m.tangents.len(), m.positions.len());
        // The shared edge's two vertices get a copy each: 4 + 2 vertices.
        assert_eq!(m.positions.len(), 6);
        for (f, expect_x) in [(0usize, 1.0f32), (1, -1.0)] {
            for &i in &m.indices[f] {
                let t = m.tangents[i as usize];
                // Tangent along +u: +x on the left island, −x on the mirrored one; the
                // bitangent (w · n × t) points along image-up (+y here) on both.
                assert!(
                    (t.x - expect_x).abs() < 1e-5 && t.y.abs() < 1e-5,
                    "face {f}: {t:?}"
                );
                let b = Vec3::Z.cross(t.truncate()) * t.w;
                assert!((b - Vec3::Y).length() < 1e-5, "face {f}: bitangent {b:?}");
            }
        }
        // Positions and uvs of the split copies are the originals'.
        assert_eq!(m.positions[4], m.positions[1]);
        assert_eq!(m.uvs[5], m.uvs[2]);
    }

    #[test]
    fn no_uvs_no_tangents() {
        let mut m = mirrored();
        m.uvs.clear();
        assert!(!generate(&mut m));
        assert!(m.tangents.is_empty());
    }
}
