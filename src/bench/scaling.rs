//! Scaling: frame time against triangle count (the `spheres` grid re-tessellated), against
//! resolution (`spheres` at several sizes) and against worker threads.

use super::sweep::{bar, measure_cpu, prepare};
use super::{Config, Results, Row, ScalingConfig, SceneSpec};
use crate::env::ibl::IblSettings;
use crate::error::{Error, Result};
use crate::render::RenderOptions;
use crate::scene::Scene;
use crate::scene::primitives::uv_sphere;

/// Sphere segments (rings = segments / 2) such that `spheres` UV spheres total about
/// `target` triangles: a sphere of s segments has 2·s·(s/2 − 1) triangles.
pub fn segments_for(target: u64, spheres: u64) -> u32 {
    let per = |s: u64| 2 * s * (s / 2 - 1) * spheres;
    (4..=4096u64)
        .step_by(2)
        .min_by_key(|&s| per(s).abs_diff(target))
        .unwrap_or(4) as u32
}

/// `scene` with every mesh replaced by a UV sphere of the same size, transform and material
/// at `segments` × `segments / 2`.
pub fn retessellate(scene: &Scene, segments: u32) -> Scene {
    let mut s = scene.clone();
    for m in &mut s.meshes {
        let (lo, hi) = m.bounds();
        let radius = ((hi.x - lo.x) * 0.5).max(1e-3);
        let sphere = uv_sphere(radius, segments, segments / 2);
        m.positions = sphere.positions;
        m.normals = sphere.normals;
        m.indices = sphere.indices;
    }
    s
}

/// All three scaling runs on `spheres`.
pub fn run_scaling(config: &Config, sc: &ScalingConfig, res: &mut Results) -> Result<()> {
    let spec = SceneSpec::new("spheres", None);
    let n = sc.triangles.len() + sc.resolutions.len() + sc.threads.len();
    let pb = bar(n as u64, "scaling", config.progress);
    let base = spec.load(sc.triangles_size.0, sc.triangles_size.1)?;
    let (ibl, _, _) = prepare(&base, &IblSettings::default())?;
    let opts = RenderOptions::ALL_SKIPS;

    for &t in &sc.triangles {
        pb.set_message(format!("{t} triangles"));
        let scene = retessellate(&base, segments_for(t, base.meshes.len() as u64));
        let row = measure_cpu(&scene, ibl.as_ref(), opts, config.runs, None)?;
        res.rows.push(Row {
            section: "triangles".into(),
            scene: "spheres".into(),
            knob: "triangles".into(),
            value: t.to_string(),
            ..row
        });
        pb.inc(1);
    }
    for &(w, h) in &sc.resolutions {
        pb.set_message(format!("{w}x{h}"));
        let scene = spec.load(w, h)?;
        let row = measure_cpu(&scene, ibl.as_ref(), opts, config.runs, None)?;
        res.rows.push(Row {
            section: "resolution".into(),
            scene: "spheres".into(),
            knob: "pixels".into(),
            value: format!("{w}x{h}"),
            ..row
        });
        pb.inc(1);
    }
    let scene = spec.load(sc.threads_size.0, sc.threads_size.1)?;
    for &t in &sc.threads {
        pb.set_message(format!("{t} threads"));
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .map_err(|e| Error::invalid(format!("cannot start {t} threads: {e}")))?;
        let row = pool.install(|| measure_cpu(&scene, ibl.as_ref(), opts, config.runs, None))?;
        res.rows.push(Row {
            section: "threads".into(),
            scene: "spheres".into(),
            knob: "threads".into(),
            value: t.to_string(),
            ..row
        });
        pb.inc(1);
    }
    pb.finish_and_clear();
    Ok(())
}
