//! CPU cost of PNG encoding: `perf stat -e task-clock cargo run --release --example
//! png_encode -- IMAGE.png MODE N` encodes the (RGB8) image N times with MODE = `fast`
//! (the default: the `png` crate's fdeflate path with the Paeth filter), `best`, or `none`
//! (decode only: the baseline to subtract). Prints the encoded size.
use specula::internals::output::{self, PngCompression};
use std::path::Path;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let img = image::open(&a[1]).expect("read PNG").into_rgb8();
    let (w, h) = img.dimensions();
    let px = img.into_raw();
    let n: usize = a.get(3).and_then(|s| s.parse().ok()).unwrap_or(10);
    let p = Path::new("x.png");
    let mut size = 0;
    for _ in 0..n {
        size = match a[2].as_str() {
            "fast" => output::encode_png(p, w, h, &px, PngCompression::Fast)
                .unwrap()
                .len(),
            "best" => output::encode_png(p, w, h, &px, PngCompression::Best)
                .unwrap()
                .len(),
            _ => 0,
        };
    }
    println!("{w}x{h} {} x{n}: {size} bytes", a[2]);
}
