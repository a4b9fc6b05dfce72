//! Rewrite OpenEXR environment maps with every negative, NaN or infinite sample set to 0 —
//! exactly what the loader's `clean` does to them — keeping their channels, sample type
//! (half), compression and attributes, so the loaded map is unchanged bit for bit and the
//! loader no longer needs to warn. Used once on the bundled `assets/env/*.exr`
//! (see assets/LICENSES.md):
//!
//! `cargo run --release --example clean_env_maps -- assets/env/*.exr`
//!
//! Prints per file how many samples were replaced.

use exr::prelude::*;

fn main() -> std::process::ExitCode {
    let mut failed = false;
    for path in std::env::args().skip(1) {
        match clean(&path) {
            Ok(n) => println!("{path}: replaced {n} samples"),
            Err(e) => {
                eprintln!("{path}: {e}");
                failed = true;
            }
        }
    }
    if failed {
        std::process::ExitCode::FAILURE
    } else {
        std::process::ExitCode::SUCCESS
    }
}

fn clean(path: &str) -> std::result::Result<usize, Error> {
    let mut image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .all_layers()
        .all_attributes()
        .from_file(path)?;
    let mut replaced = 0;
    for layer in &mut image.layer_data {
        for ch in &mut layer.channel_data.list {
            // The loader keeps a sample only when it is finite and > 0 (−0 reads as 0).
            let mut fix = |v: f32| {
                let bad = !v.is_finite() || v < 0.0 || v.is_sign_negative();
                replaced += bad as usize;
                bad
            };
            match &mut ch.sample_data {
                FlatSamples::F16(v) => v.iter_mut().for_each(|x| {
                    if fix(x.to_f32()) {
                        *x = f16::ZERO;
                    }
                }),
                FlatSamples::F32(v) => v.iter_mut().for_each(|x| {
                    if fix(*x) {
                        *x = 0.0;
                    }
                }),
                FlatSamples::U32(_) => {}
            }
        }
    }
    image.write().to_file(path)?;
    Ok(replaced)
}
