//! What a cache-miss image-light prepare costs, stage by stage:
//! `cargo run --release --example prepare_cost -- [scene] [runs]`.
//!
//! For the scene's environment (default `spheres`, the studio map) at the default
//! [`IblSettings`], this times each stage of [`IblData::build`] — the DFG table, SH9, the
//! radiance cube and its mips, the prefiltered specular levels, the irradiance cube — on
//! the rayon pool as the renderer runs them (`RAYON_NUM_THREADS=1` for one core), `runs`
//! times (default 5), and prints the median wall time of each. It also prints an FNV-1a
//! digest of every texel and table entry built, so that a change meant to keep the
//! prepared data bit-identical can be checked by comparing the digest before and after.
//! With `SPLIT=1` it also times the radiance cube's three parts (conversion, mips,
//! borders) and the scalar conversion `Faces::from_env_scalar`, with the largest relative
//! difference between the two conversions.
use specula::internals::env::cubemap::{CubeMips, Faces, radiance_cube};
use specula::internals::env::dfg::DfgLut;
use specula::internals::env::ibl::{CubeTexel, DFG_SAMPLES, DiffuseMode, IblSettings};
use specula::internals::env::sh::{self, Sh9};
use specula::internals::env::{load, prefilter};
use std::time::Instant;

fn digest(h: &mut u64, words: impl IntoIterator<Item = f32>) {
    for w in words {
        for b in w.to_bits().to_le_bytes() {
            *h = (*h ^ b as u64).wrapping_mul(0x100_0000_01b3);
        }
    }
}

fn faces_words(f: &Faces) -> impl Iterator<Item = f32> + '_ {
    f.data.iter().flat_map(|v| v.to_array())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scene = specula::load(args.get(1).map(String::as_str).unwrap_or("spheres")).unwrap();
    let runs: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(5);
    let (env, _) = load::load_environment(&scene.environment).unwrap();
    let s = IblSettings::default();
    let n = s.face_size as usize;
    let names = [
        "dfg",
        "sh9",
        "radiance cube",
        "prefilter",
        "irradiance",
        "total",
    ];
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for run in 0..runs {
        let t0 = Instant::now();
        let lut = DfgLut::new(s.lut_size as usize, DFG_SAMPLES, s.geometry);
        let t1 = Instant::now();
        let sh = Sh9::from_env(&env);
        let t2 = Instant::now();
        let (chain, radiance) = radiance_cube::<CubeTexel>(&env, n);
        let t3 = Instant::now();
        if std::env::var_os("SPLIT").is_some() {
            let a = Instant::now();
            let f = Faces::from_env(&env, n);
            let b = Instant::now();
            let c = f.clone().mip_chain();
            let d = Instant::now();
            let _ = CubeMips::<CubeTexel>::from_levels(&c);
            let e = Instant::now();
            let ms = |x: Instant, y: Instant| (y - x).as_secs_f64() * 1e3;
            let old = Faces::from_env_scalar(&env, n);
            let g = Instant::now();
            let worst = f
                .data
                .iter()
                .zip(&old.data)
                .map(|(a, b)| ((*a - *b).abs().max_element() / b.max_element().max(1e-3)) as f64)
                .fold(0.0, f64::max);
            println!(
                "    from_env {:.2} (scalar {:.2}, worst rel diff {worst:.2e}) mip_chain {:.2} from_levels {:.2}",
                ms(a, b),
                ms(e, g),
                ms(b, d),
                ms(d, e)
            );
        }
        let spec = prefilter::prefilter(
            &radiance,
            &chain,
            s.specular_mips as usize,
            n,
            s.prefilter_samples,
        );
        let _specular = CubeMips::<CubeTexel>::from_levels(&spec);
        let t4 = Instant::now();
        let irr = (s.diffuse == DiffuseMode::Cubemap).then(|| {
            let src: &Faces = chain
                .iter()
                .find(|f| f.size <= 32)
                .unwrap_or(&chain[chain.len() - 1]);
            sh::irradiance_faces(src, s.irradiance_face_size as usize)
        });
        let t5 = Instant::now();
        let stamps = [t0, t1, t2, t3, t4, t5];
        for k in 0..5 {
            times[k].push((stamps[k + 1] - stamps[k]).as_secs_f64() * 1e3);
        }
        times[5].push((t5 - t0).as_secs_f64() * 1e3);
        if run == 0 {
            digest(&mut h, lut.ab.iter().flat_map(|e| *e));
            digest(&mut h, sh.c.iter().flat_map(|v| v.to_array()));
            for f in chain.iter().chain(&spec).chain(irr.iter()) {
                digest(&mut h, faces_words(f));
            }
        }
    }
    println!(
        "prepare stages, {} runs, {} threads:",
        runs,
        rayon::current_num_threads()
    );
    for (name, t) in names.iter().zip(&mut times) {
        t.sort_by(f64::total_cmp);
        println!("  {name:<14} median {:8.2} ms", t[t.len() / 2]);
    }
    println!("digest {h:016x}");
}
