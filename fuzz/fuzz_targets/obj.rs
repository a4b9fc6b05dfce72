//! Fuzz the OBJ mesh loader: any bytes must give a mesh whose indices are in range and
//! whose vertices and normals are finite, or one error line — never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    match specula::internals::scene::obj::parse(data, Path::new("fuzz.obj")) {
        Ok((mesh, _warnings)) => {
            let n = mesh.positions.len() as u32;
            assert_eq!(mesh.normals.len(), mesh.positions.len());
            for t in &mesh.indices {
                assert!(t.iter().all(|&i| i < n));
                assert!(t.iter().all(|&i| mesh.positions[i as usize].is_finite()));
            }
            assert!(mesh.normals.iter().all(|v| v.is_finite()));
        }
        Err(e) => assert!(!e.to_string().contains('\n'), "multi-line error: {e}"),
    }
});
