//! Accuracy of merged-surface MSAA against the exact per-triangle mode, 1× and SSAA 4:
//! `cargo run --release --example msaa_merge -- [OUT_DIR] [SCENE-MAP ...]` reads (or renders)
//! the bench's cached references under `OUT_DIR/refs/` (default `/work/bench-refs`; 960×540,
//! visibility off, noise 0.04, two seeds), renders each scene at the bench's settings
//! (shadows off) with `--msaa 1`, `4`, `4 --msaa-exact` and `--ssaa 4`, and prints FLIP
//! against the reference (with its noise and two-seed floor), the merged 4× against the exact
//! 4× (mean, p99, max FLIP) and both against SSAA 4 (edge quality), and the pair counts.
use specula::internals::bench::SceneSpec;
use specula::internals::bench::sweep::{prepare, reference};
use specula::internals::compare::compare;
use specula::internals::env::ibl::IblSettings;
use specula::internals::render::{self, RenderOptions};
use specula::internals::shade::ImageLight;
use std::path::PathBuf;

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let out = PathBuf::from(a.first().map_or("/work/bench-refs", String::as_str));
    let names: Vec<String> = if a.len() > 1 {
        a[1..].to_vec()
    } else {
        [
            "spheres-studio",
            "spheres-esplanade",
            "suzanne-studio",
            "bunny-studio",
        ]
        .map(String::from)
        .to_vec()
    };
    for name in names {
        let (scene, map) = name.split_once('-').expect("SCENE-MAP");
        let spec = SceneSpec::new(scene, Some(map));
        let s = spec.load(960, 540).expect("scene");
        let (ibl, _, _) = prepare(&s, &IblSettings::default()).expect("image light");
        let (refpx, info) =
            reference(&s, &spec.label(), 1024, Some(0.04), &out, false).expect("reference");
        let light = ibl.as_ref().map(|i| i as &dyn ImageLight);
        let run = |msaa: u32, exact: bool, ssaa: u32| {
            let opts = RenderOptions {
                msaa,
                msaa_exact: exact,
                ssaa,
                ..RenderOptions::ALL_SKIPS
            };
            let (f, st) = render::render(&s, 960, 540, light, opts);
            (f.linear(), st)
        };
        let (one, _) = run(1, false, 1);
        let (merged, st) = run(4, false, 1);
        let (exact, stx) = run(4, true, 1);
        let (ss4, _) = run(1, false, 4);
        let flip = |r: &[glam::Vec3], t: &[glam::Vec3]| {
            let (m, map) = compare(r, t, 960, 540).expect("compare");
            let max = map.iter().copied().fold(0.0f32, f32::max);
            (m.flip_mean, m.flip_p99, max)
        };
        let f1 = flip(&refpx, &one).0;
        let fm = flip(&refpx, &merged).0;
        let fx = flip(&refpx, &exact).0;
        let (mx, mx99, mxmax) = flip(&exact, &merged);
        let (sm, _, smax) = flip(&ss4, &merged);
        let (sx, _, sxmax) = flip(&ss4, &exact);
        let (s1, _, s1max) = flip(&ss4, &one);
        println!(
            "{name}: ref noise {:.4} floor {:.4} | FLIP vs ref: 1x {f1:.4}, 4x merged {fm:.4}, 4x exact {fx:.4} | merged vs exact: mean {mx:.5} p99 {mx99:.4} max {mxmax:.4} | vs ssaa4: 1x {s1:.4} (max {s1max:.3}), merged {sm:.4} (max {smax:.3}), exact {sx:.4} (max {sxmax:.3}) | pairs: merged {} ({} folded), exact {}",
            info.mean_rel_std_error,
            info.floor_flip.unwrap_or(f64::NAN),
            st.visible_pixels,
            st.msaa_merged_pairs,
            stx.visible_pixels
        );
    }
}
