//! `specula bench` machinery on a tiny configuration (one scene at 64×36, one knob, one
//! run): the report files are written and parse; the Pareto front is right on hand-made
//! points. CI never runs the real benchmark.

use specula::internals::bench::plot::pareto_front;
use specula::internals::bench::{Config, Knobs, SceneSpec, run_config};

fn tiny() -> Config {
    Config {
        quick: true,
        width: 64,
        height: 36,
        error_size: None,
        ref_spp: 4,
        ref_noise: None,
        runs: 1,
        scenes: vec![SceneSpec::new("lights", None)],
        knobs: Knobs {
            face_size: vec![],
            prefilter_samples: vec![],
            diffuse: vec![],
            multiscatter: vec![],
            ibl_direction: vec![],
            ibl_lights: vec![],
            ssaa: vec![1, 2],
            msaa: vec![4],
            ibl_mc_samples: vec![],
            ibl_fis_samples: vec![],
            quality: vec![],
        },
        skips: false,
        gpu: false,
        headline: None,
        large: None,
        scaling: None,
        plots: false,
        progress: false,
    }
}

#[test]
fn tiny_bench_writes_csv_md_and_json() {
    let dir = std::env::temp_dir().join(format!("specula-bench-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let res = run_config(&tiny(), &dir, "specula bench (test)").unwrap();
    // default + ssaa 1 + ssaa 2 + msaa 4.
    assert_eq!(res.rows.len(), 4, "{:?}", res.rows);
    assert!(
        res.rows
            .iter()
            .all(|r| r.median_ms > 0.0 && r.flip_mean.is_some())
    );

    let csv = std::fs::read_to_string(dir.join("results.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        header,
        specula::internals::bench::report::CSV_HEADER
            .split(',')
            .collect::<Vec<_>>()
    );
    let body: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(body.len(), 4);
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    for row in &body {
        assert_eq!(row.len(), header.len());
        assert_eq!(row[col("scene")], "lights-none");
        assert!(row[col("median_ms")].parse::<f64>().unwrap() > 0.0);
        let flip: f64 = row[col("flip_mean")].parse().unwrap();
        assert!((0.0..=1.0).contains(&flip));
    }
    assert!(
        body.iter()
            .any(|r| r[col("knob")] == "ssaa" && r[col("value")] == "2")
    );

    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(json["scenes"][0]["scene"], "lights-none");
    assert!(json["scenes"][0]["cpu_median_ms"].as_f64().unwrap() > 0.0);
    assert!(json["scenes"][0]["lavapipe_median_ms"].is_null());
    assert!(json["machine"]["cores"].as_u64().unwrap() >= 1);
    assert!(
        json["references"][0]["mean_rel_std_error"]
            .as_f64()
            .is_some()
    );
    let md = std::fs::read_to_string(dir.join("results.md")).unwrap();
    assert!(md.contains("| lights-none | ssaa | 2 |"), "{md}");
    assert!(md.contains("| lights-none | msaa | 4 |"), "{md}");

    // The reference is cached: a second run reads it instead of rendering.
    let again = run_config(&tiny(), &dir, "specula bench (test)").unwrap();
    assert_eq!(again.refs[0].seconds, None);
    assert_eq!(
        again.refs[0].mean_rel_std_error,
        res.refs[0].mean_rel_std_error
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn pareto_front_on_hand_made_points() {
    // (time, error): 0, 1, 3 are the front; 2 is beaten by 1; 4 ties 3 in time and is worse;
    // 5 has no error value.
    let pts = [
        (10.0, 0.05),
        (2.0, 0.2),
        (3.0, 0.3),
        (1.0, 0.5),
        (1.0, 0.6),
        (0.5, f64::NAN),
    ];
    assert_eq!(pareto_front(&pts), vec![3, 1, 0]);
    assert!(pareto_front(&[]).is_empty());
    // Equal points dominate neither each other: both stay.
    assert_eq!(pareto_front(&[(1.0, 1.0), (1.0, 1.0)]), vec![0, 1]);
}

#[test]
fn every_scene_at_the_large_size_gets_a_row_and_a_table() {
    // Without lavapipe (gpu off here) the CPU rows are still measured at the large size;
    // the report's table lists every scene with its CPU time and no speed-up.
    let dir = std::env::temp_dir().join(format!("specula-bench-large-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let config = Config {
        scenes: vec![
            SceneSpec::new("lights", None),
            SceneSpec::new("spheres", None),
        ],
        large: Some((48, 27)),
        ..tiny()
    };
    let res = run_config(&config, &dir, "specula bench (test)").unwrap();
    let large: Vec<_> = res.rows.iter().filter(|r| r.section == "large").collect();
    assert_eq!(large.len(), 2, "{large:?}");
    for r in &large {
        assert_eq!((r.width, r.height, r.backend.as_str()), (48, 27, "cpu"));
        assert!(r.median_ms > 0.0 && r.flip_mean.is_none(), "{r:?}");
    }
    let md = std::fs::read_to_string(dir.join("results.md")).unwrap();
    let table = md
        .split("## Every scene at 48x27")
        .nth(1)
        .expect("the large table is written");
    assert!(
        table.contains("| lights-none |") && table.contains("| spheres-none |"),
        "{table}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(json["large"].as_array().map(Vec::len), Some(2));
}

#[test]
fn tiny_bench_with_a_noise_target_states_the_two_seed_floor() {
    let dir = std::env::temp_dir().join(format!("specula-bench-floor-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let config = Config {
        ref_spp: 256,
        ref_noise: Some(0.3),
        ..tiny()
    };
    let res = run_config(&config, &dir, "specula bench (test)").unwrap();
    let r = &res.refs[0];
    assert_eq!(r.noise_target, Some(0.3));
    assert!(
        r.mean_rel_std_error <= 0.3 && r.spp.is_multiple_of(16),
        "{r:?}"
    );
    let floor = r.floor_flip.expect("two seeds give a floor");
    assert!(floor > 0.0 && floor < 0.5, "{floor}");
    // Both seeds are cached under their own names.
    assert!(dir.join("refs/lights-none-64x36-256-n0.3m2.exr").exists());
    assert!(
        dir.join("refs/lights-none-64x36-256-n0.3m2-s1.exr")
            .exists()
    );
    let md = std::fs::read_to_string(dir.join("results.md")).unwrap();
    assert!(md.contains("two-seed FLIP floor"), "{md}");
    let again = run_config(&config, &dir, "specula bench (test)").unwrap();
    assert_eq!(
        again.refs[0].floor_flip,
        Some(floor),
        "the same from the cache"
    );
    assert_eq!(again.refs[0].seconds, None);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A hand-made run: one swept scene with a reference whose two-seed floor is known, and a
/// headline pair (CPU, lavapipe) at its own size with its own reference.
fn hand_made_results(floor: Option<f64>) -> specula::internals::bench::Results {
    use specula::internals::bench::{RefInfo, Results, Row};
    let row = |section: &str, knob: &str, value: &str, backend: &str, w, h, ms, flip| Row {
        section: section.into(),
        scene: "lights-none".into(),
        knob: knob.into(),
        value: value.into(),
        backend: backend.into(),
        width: w,
        height: h,
        median_ms: ms,
        flip_mean: Some(flip),
        relmse: Some(0.01),
        psnr: Some(30.0),
        ..Row::default()
    };
    let reference = |w, h, floor_flip| RefInfo {
        scene: "lights-none".into(),
        width: w,
        height: h,
        spp: 256,
        mean_rel_std_error: 0.0123,
        noise_target: Some(0.04),
        floor_flip,
        path: "refs/x.exr".into(),
        seconds: None,
    };
    Results {
        rows: vec![
            row("sweep", "default", "default", "cpu", 64, 36, 2.0, 0.08),
            row("sweep", "ssaa", "1", "cpu", 64, 36, 2.0, 0.08),
            row("sweep", "ssaa", "2", "cpu", 64, 36, 6.0, 0.05),
            row(
                "headline", "default", "default", "cpu", 128, 72, 4.0, 0.0625,
            ),
            row(
                "headline", "default", "default", "lavapipe", 128, 72, 40.0, 0.0750,
            ),
        ],
        refs: vec![reference(64, 36, floor), reference(128, 72, Some(0.0200))],
        error_size: None,
        gpu_note: "lavapipe: test".into(),
        notes: vec![],
    }
}

#[test]
fn headline_error_table_states_the_reference_noise_and_floor() {
    use specula::internals::bench::report::headline_errors;
    let md = headline_errors(&hand_made_results(Some(0.01)));
    // The headline's own (128×72) reference, not the sweep's.
    assert!(md.contains("lights-none 128x72"), "{md}");
    assert!(md.contains("mean relative standard error 0.0123"), "{md}");
    assert!(md.contains("two-seed FLIP floor 0.0200"), "{md}");
    // FLIP above the floor: 0.0625 − 0.02 and 0.0750 − 0.02.
    assert!(md.contains("| CPU | 4.00 | 0.0625 | 0.0425 |"), "{md}");
    assert!(
        md.contains("| lavapipe | 40.00 | 0.0750 | 0.0550 |"),
        "{md}"
    );
    // No headline, no table.
    let mut res = hand_made_results(None);
    res.rows.retain(|r| r.section != "headline");
    assert!(headline_errors(&res).is_empty());
}

#[test]
fn headline_states_msaa_and_high_cost_and_error_against_the_targets() {
    use specula::internals::bench::Row;
    use specula::internals::bench::report::{headline_errors, headline_targets};
    let mut res = hand_made_results(Some(0.01));
    let at = |knob: &str, value: &str, ms, flip| Row {
        section: "headline".into(),
        scene: "lights-none".into(),
        knob: knob.into(),
        value: value.into(),
        backend: "cpu".into(),
        width: 128,
        height: 72,
        median_ms: ms,
        flip_mean: Some(flip),
        ..Row::default()
    };
    // Against the 4 ms default: 4× MSAA at 1.45× (met) with FLIP 0.0400 (met); `high` at
    // 3.5× (not met) with FLIP 0.0290 (met).
    res.rows.push(at("msaa", "4", 5.8, 0.04));
    res.rows.push(at("quality", "high", 14.0, 0.029));
    let md = headline_errors(&res);
    assert!(
        md.contains("| CPU, 4× MSAA | 5.80 | 0.0400 | 0.0200 |"),
        "{md}"
    );
    assert!(
        md.contains("| CPU, --quality high | 14.00 | 0.0290 | 0.0090 |"),
        "{md}"
    );
    let t = headline_targets(&res);
    let find = |needle: &str| {
        t.iter()
            .find(|(s, _)| s.contains(needle))
            .unwrap_or_else(|| panic!("no verdict with {needle:?}: {t:?}"))
            .1
    };
    assert_eq!(find("4× MSAA 5.80 ms = 1.45×"), Some(true));
    assert_eq!(find("4× MSAA FLIP mean 0.0400"), Some(true));
    assert_eq!(find("--quality high 14.00 ms = 3.50×"), Some(false));
    assert_eq!(find("--quality high FLIP mean 0.0290"), Some(true));
    // Rows of another size are not the headline's.
    res.rows
        .iter_mut()
        .filter(|r| r.knob != "default")
        .for_each(|r| r.width = 64);
    assert!(!headline_errors(&res).contains("MSAA"));
}

#[test]
fn time_vs_error_plot_draws_the_reference_floor() {
    use specula::internals::bench::plot::write_plots;
    let dir = std::env::temp_dir().join(format!("specula-bench-plot-{}", std::process::id()));
    let config = specula::internals::bench::Config {
        scaling: None,
        ..tiny()
    };
    let draw = |floor: Option<f64>, name: &str| {
        let d = dir.join(name);
        std::fs::create_dir_all(&d).unwrap();
        write_plots(&config, &d, &hand_made_results(floor))
            .map(|_| image::open(d.join("time_vs_error.png")).unwrap().to_rgb8())
    };
    match (draw(Some(0.01), "floor"), draw(None, "none")) {
        (Ok(with), Ok(without)) => {
            // The dashed floor is drawn in grey (120, 120, 120) across the plot (~900 px
            // wide, 2 px thick, dashes 8 on 5 off: ~1100 px); anti-aliased text may hold a
            // few pixels of that grey too, so count the difference.
            let grey =
                |img: &image::RgbImage| img.pixels().filter(|p| p.0 == [120, 120, 120]).count();
            let (a, b) = (grey(&with), grey(&without));
            assert!(a > b + 500, "{a} grey pixels with the floor, {b} without");
        }
        // A machine without a TrueType font writes no plots, and says which files it tried.
        (Err(e), _) | (_, Err(e)) => assert!(e.to_string().contains("TrueType"), "{e}"),
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn errors_are_measured_at_the_error_size_against_the_two_seed_mean() {
    // Timed at 64×36, errors at 48×27: the rows keep the timed size, the reference is at
    // the error size, and every error is the one a bench run at 48×27 measures (the same
    // cached reference, the same deterministic frames).
    let dir = std::env::temp_dir().join(format!("specula-bench-errsize-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let config = Config {
        error_size: Some((48, 27)),
        ref_spp: 256,
        ref_noise: Some(0.3),
        ..tiny()
    };
    let res = run_config(&config, &dir, "specula bench (test)").unwrap();
    assert_eq!(res.refs.len(), 1);
    let r = &res.refs[0];
    assert_eq!((r.width, r.height), (48, 27), "{r:?}");
    assert!(res.rows.iter().all(|x| (x.width, x.height) == (64, 36)));
    // The mean of the two seeds: spp of both, noise of the mean at most the target.
    let seed_spp = |name: &str| {
        let text = std::fs::read_to_string(dir.join("refs").join(name)).unwrap();
        let json: serde_json::Value = serde_json::from_str(&text).unwrap();
        json["spp"].as_u64().unwrap() as u32
    };
    let (s0, s1) = (
        seed_spp("lights-none-48x27-256-n0.3m2.noise.json"),
        seed_spp("lights-none-48x27-256-n0.3m2-s1.noise.json"),
    );
    assert_eq!(r.spp, s0 + s1);
    assert!(r.mean_rel_std_error <= 0.3, "{r:?}");
    let floor = r.floor_flip.expect("two seeds give a floor");
    // Each error is printed beside its reference's noise and floor.
    let md = std::fs::read_to_string(dir.join("results.md")).unwrap();
    let line = md
        .lines()
        .find(|l| l.starts_with("| lights-none | ssaa | 2 |"))
        .expect("the ssaa 2 row");
    let beside = format!("| {:.4} | {floor:.4} |", r.mean_rel_std_error);
    assert!(line.contains(&beside), "{line} lacks {beside}");
    assert!(md.contains("measured at 48x27"), "{md}");

    let at_error_size = run_config(
        &Config {
            width: 48,
            height: 27,
            ..config.clone()
        },
        &dir,
        "specula bench (test)",
    )
    .unwrap();
    assert_eq!(
        at_error_size.refs[0].seconds, None,
        "the same cached reference"
    );
    for (a, b) in res.rows.iter().zip(&at_error_size.rows) {
        assert_eq!((&a.knob, &a.value), (&b.knob, &b.value));
        assert_eq!(a.flip_mean, b.flip_mean, "{} {}", a.knob, a.value);
        assert_eq!(a.relmse, b.relmse, "{} {}", a.knob, a.value);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The full bench's reference cost, measured at one thread (`cargo test --release --test
/// integration -- --ignored reference_cost --nocapture`): each bench scene's reference at
/// the error size, 128 samples (8 passes, so the batch-means noise is estimated), and the
/// samples per second of its render loop; from these, the samples each seed needs for its
/// share of the full noise target (noise ∝ 1/√spp) and their one-thread seconds. The
/// numbers go to docs/performance.md ("References"); asserts only that they are sane.
#[test]
#[ignore]
fn reference_cost_of_the_full_bench_at_one_thread() {
    use specula::internals::pathtrace::{ReferenceSettings, render_reference};
    let full = Config::full();
    let (w, h) = full.error_dims();
    let seed_target = full.ref_noise.unwrap() * std::f64::consts::SQRT_2;
    let mut total = 0.0;
    let hl = full.headline.clone().unwrap();
    let mut headline_rate = None;
    for spec in &full.scenes {
        let s = spec.load(w, h).unwrap();
        let (env, _) = specula::internals::env::load::load_environment(&s.environment).unwrap();
        let set = ReferenceSettings {
            visibility: false,
            noise: Some(1e-6),
            threads: Some(1),
            ..ReferenceSettings::for_scene(&s, 128)
        };
        let img = render_reference(&s, &env, &set, false).unwrap();
        assert!(img.radiance.iter().all(|c| c.is_finite()));
        let need = (128.0 * (img.mean_rel_std_error / seed_target).powi(2))
            .max(64.0)
            .min(full.ref_spp as f64);
        let secs = 2.0 * need * (w * h) as f64 / img.samples_per_sec;
        total += secs;
        if *spec == hl.scene {
            headline_rate = Some(img.samples_per_sec);
        }
        println!(
            "{}: {w}x{h} 128 spp noise {:.4}, {:.0} samples/s (1 thread); per seed {need:.0} spp for {seed_target:.4}; two seeds {secs:.0} s at 1 thread",
            spec.label(),
            img.mean_rel_std_error,
            img.samples_per_sec
        );
    }
    // The headline's reference at its size: its target needs fewer than the 64 samples per
    // seed a progressive render takes at least (4 passes), at the swept scene's rate.
    let rate = headline_rate.expect("the headline scene is a bench scene");
    let hl_secs = 2.0 * 64.0 * (hl.width * hl.height) as f64 / rate;
    total += hl_secs;
    println!(
        "headline {} {}x{}: two seeds of 64 spp, {hl_secs:.0} s at 1 thread",
        hl.scene.label(),
        hl.width,
        hl.height
    );
    println!(
        "total: {total:.0} s at 1 thread, {:.0} s on 2 cores",
        total / 2.0
    );
}

#[test]
fn two_seed_mean_weights_by_samples_and_divides_the_spread() {
    use glam::Vec3;
    use specula::internals::bench::sweep::two_seed_mean;
    let a = [Vec3::splat(1.0), Vec3::new(2.0, 0.0, 4.0)];
    let b = [Vec3::splat(3.0), Vec3::new(2.0, 4.0, 0.0)];
    // 16 and 48 samples: weights 1/4 and 3/4.
    let (px, rel) = two_seed_mean((&a, 16, 0.2), (&b, 48, 0.2 / 3f64.sqrt()));
    assert_eq!(px, vec![Vec3::splat(2.5), Vec3::new(2.0, 3.0, 1.0)]);
    // Both seeds have per-sample spread 0.2·√16 = (0.2/√3)·√48 = 0.8: over 64 samples the
    // mean's error is 0.8/8.
    assert!((rel - 0.1).abs() < 1e-12, "{rel}");
    // Equal samples: the plain mean, √2 less noisy than either.
    let (px, rel) = two_seed_mean((&a, 32, 0.02), (&b, 32, 0.02));
    assert_eq!(px[0], Vec3::splat(2.0));
    assert!((rel - 0.02 / 2f64.sqrt()).abs() < 1e-12, "{rel}");
}
