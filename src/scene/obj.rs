//! Wavefront OBJ meshes through `tobj`.
//!
//! Takes: an `.obj` file (faces of any size are triangulated, all objects merged into one
//! mesh). Produces: an indexed [`Mesh`] with one normal per vertex, plus warnings for what
//! was repaired. Triangles that touch a NaN/Inf vertex are dropped and counted; normals
//! that are missing or unusable are generated (area-weighted face normals).

use super::Mesh;
use crate::error::{Error, Result};
use glam::Vec3;
use std::path::Path;

/// Load an OBJ file; returns the mesh and warnings.
pub fn load(path: &Path) -> Result<(Mesh, Vec<String>)> {
    let bytes = crate::assets::read(path)?;
    parse(&bytes, path)
}

/// Parse OBJ text (`path` names it in messages).
pub fn parse(bytes: &[u8], path: &Path) -> Result<(Mesh, Vec<String>)> {
    let opts = tobj::LoadOptions { triangulate: true, single_index: true, ..Default::default() };
    let mut reader = std::io::BufReader::new(bytes);
    let (models, _) = tobj::load_obj_buf(&mut reader, &opts, |_| Err(tobj::LoadError::OpenFileFailed))
        .map_err(|e| Error::file(path, format!("malformed OBJ: {e}")))?;
    let mut positions = Vec::new();
    let mut normals = Vec::new();
    let mut indices = Vec::new();
    let mut have_normals = true;
    for m in &models {
        let mesh = &m.mesh;
        let base = positions.len() as u32;
        let nv = mesh.positions.len() / 3;
        positions.extend(mesh.positions.chunks_exact(3).map(|p| Vec3::new(p[0], p[1], p[2])));
        if mesh.normals.len() == mesh.positions.len() {
            normals.extend(mesh.normals.chunks_exact(3).map(|n| Vec3::new(n[0], n[1], n[2])));
        } else {
            have_normals = false;
            normals.extend(std::iter::repeat_n(Vec3::ZERO, nv));
        }
        for t in mesh.indices.chunks_exact(3) {
            if t.iter().any(|&i| i as usize >= nv) {
                return Err(Error::file(path, format!("face index {} out of bounds", t.iter().max().unwrap_or(&0) + 1)));
            }
            indices.push([base + t[0], base + t[1], base + t[2]]);
        }
    }
    if indices.is_empty() {
        return Err(Error::file(path, "OBJ contains no faces"));
    }
    let mut warnings = Vec::new();
    let (indices, dropped) = drop_non_finite(&positions, indices);
    if dropped > 0 {
        warnings.push(format!("{}: dropped {dropped} triangles with NaN/Inf vertices", path.display()));
    }
    if indices.is_empty() {
        return Err(Error::file(path, "no triangle with finite vertices"));
    }
    let bad_normals = normals.iter().filter(|n| !n.is_finite() || n.length_squared() < 1e-12).count();
    if !have_normals || bad_normals > 0 {
        let generated = generate_normals(&positions, &indices);
        for (n, g) in normals.iter_mut().zip(&generated) {
            if !have_normals || !n.is_finite() || n.length_squared() < 1e-12 {
                *n = *g;
            }
        }
        if have_normals {
            warnings.push(format!("{}: regenerated {bad_normals} unusable vertex normals", path.display()));
        }
    }
    for n in &mut normals {
        *n = n.try_normalize().unwrap_or(Vec3::Y);
    }
    let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    Ok((Mesh { name, positions, normals, indices, ..Default::default() }, warnings))
}

/// Remove triangles that reference a non-finite vertex; returns the rest and the count.
pub fn drop_non_finite(positions: &[Vec3], indices: Vec<[u32; 3]>) -> (Vec<[u32; 3]>, usize) {
    let before = indices.len();
    let kept: Vec<_> = indices.into_iter().filter(|t| t.iter().all(|&i| positions[i as usize].is_finite())).collect();
    let dropped = before - kept.len();
    (kept, dropped)
}

/// Area-weighted vertex normals (zero-area faces contribute nothing; isolated vertices get +Y).
pub fn generate_normals(positions: &[Vec3], indices: &[[u32; 3]]) -> Vec<Vec3> {
    let mut acc = vec![Vec3::ZERO; positions.len()];
    for t in indices {
        let [a, b, c] = t.map(|i| positions[i as usize]);
        let n = (b - a).cross(c - a);
        if n.is_finite() {
            for &i in t {
                acc[i as usize] += n;
            }
        }
    }
    acc.into_iter().map(|n| n.try_normalize().unwrap_or(Vec3::Y)).collect()
}
