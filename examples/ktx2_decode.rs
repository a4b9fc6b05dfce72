//! Decode one KTX2 file with the glTF image decoder (`scene::gltf_image::decode_ktx2`:
//! plain 8-bit formats, Basis Universal ETC1S), print the decode time, write a PNG.
//!
//! Usage: `cargo run --release --example ktx2_decode -- IN.ktx2 OUT.png [RUNS]`; the time
//! printed is the fastest of RUNS decodes (default 5). docs/textures-compressed.md quotes
//! it for 2048² ETC1S maps from `scripts/make-test-textures /tmp/tex2k 2048`.

fn main() {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 3 {
        eprintln!("usage: ktx2_decode IN.ktx2 OUT.png [RUNS]");
        std::process::exit(2);
    }
    let fail = |m: String| -> ! {
        eprintln!("ktx2_decode: error: {}: {m}", a[1]);
        std::process::exit(2)
    };
    let b = std::fs::read(&a[1]).unwrap_or_else(|e| fail(e.to_string()));
    let runs: usize = a.get(3).and_then(|r| r.parse().ok()).unwrap_or(5).max(1);
    let mut best = f64::INFINITY;
    let mut out = None;
    for _ in 0..runs {
        let t = std::time::Instant::now();
        let d = specula::internals::scene::gltf_image::decode_ktx2(&b)
            .unwrap_or_else(|e| fail(e.message()));
        best = best.min(t.elapsed().as_secs_f64() * 1e3);
        out = Some(d);
    }
    let d = out.expect("at least one run");
    println!(
        "{}: {}x{} decoded in {best:.2} ms (fastest of {runs})",
        a[1], d.width, d.height
    );
    let ct = match d.pixels.len() / (d.width as usize * d.height as usize) {
        4 => image::ColorType::Rgba8,
        3 => image::ColorType::Rgb8,
        2 => image::ColorType::La8,
        _ => image::ColorType::L8,
    };
    image::save_buffer(&a[2], &d.pixels, d.width, d.height, ct)
        .unwrap_or_else(|e| fail(e.to_string()));
}
