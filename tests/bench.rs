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
        ref_spp: 4,
        ref_noise: None,
        runs: 1,
        scenes: vec![SceneSpec::new("lights", None)],
        knobs: Knobs {
            face_size: vec![],
            prefilter_samples: vec![],
            diffuse: vec![],
            multiscatter: vec![],
            ssaa: vec![1, 2],
            ibl_mc_samples: vec![],
            ibl_fis_samples: vec![],
        },
        skips: false,
        gpu: false,
        headline: None,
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
    // default + ssaa 1 + ssaa 2.
    assert_eq!(res.rows.len(), 3, "{:?}", res.rows);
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
    assert_eq!(body.len(), 3);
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
    assert!(dir.join("refs/lights-none-64x36-256-n0.3.exr").exists());
    assert!(dir.join("refs/lights-none-64x36-256-n0.3-s1.exr").exists());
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
