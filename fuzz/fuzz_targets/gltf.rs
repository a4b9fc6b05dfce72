//! Fuzz the glTF loader: any bytes (JSON or GLB) must give meshes whose indices are in
//! range and whose vertices are finite, or one error line — never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use specula::internals::texture::TextureSet;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let mut textures = TextureSet::new();
    match specula::internals::scene::gltf::import_bytes(data, Path::new("fuzz.glb"), &mut textures, 0) {
        Ok(imp) => {
            for mesh in &imp.meshes {
                let n = mesh.positions.len() as u32;
                assert_eq!(mesh.normals.len(), mesh.positions.len());
                for t in &mesh.indices {
                    assert!(t.iter().all(|&i| i < n));
                    assert!(t.iter().all(|&i| mesh.positions[i as usize].is_finite()));
                }
                assert!((mesh.material as usize) < imp.materials.len());
            }
        }
        Err(e) => assert!(!e.to_string().contains('\n'), "multi-line error: {e}"),
    }
});
