//! PNG plots of a bench run (plotters, bitmap backend): time against error with its Pareto
//! front and lavapipe, time against triangles, time against pixels.
//!
//! Text is drawn with ab_glyph from a TrueType file read at run time (DejaVu Sans or
//! Liberation Sans from the usual system folders, or `SPECULA_FONT`): building needs no
//! font library; without a font the plots are not written and the report says so.

use super::{Config, Results, Row};
use crate::error::{Error, Result};
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

/// Indices of the points on the Pareto front of (time, error), both minimised: the points
/// that no other point matches or beats in both coordinates and beats in one. Points with
/// a non-finite coordinate are never on it. Sorted by time, then error.
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<usize> {
    let finite = |p: &(f64, f64)| p.0.is_finite() && p.1.is_finite();
    let mut front: Vec<usize> = (0..points.len())
        .filter(|&i| {
            let p = points[i];
            finite(&p)
                && !points
                    .iter()
                    .any(|q| finite(q) && q.0 <= p.0 && q.1 <= p.1 && (q.0 < p.0 || q.1 < p.1))
        })
        .collect();
    front.sort_by(|&a, &b| {
        points[a]
            .0
            .total_cmp(&points[b].0)
            .then(points[a].1.total_cmp(&points[b].1))
    });
    front
}

const FONT_PATHS: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
];

/// Register a sans-serif font with plotters once; the error says which files were tried.
fn ensure_font() -> Result<()> {
    static FONT: OnceLock<std::result::Result<(), String>> = OnceLock::new();
    FONT.get_or_init(|| {
        let mut paths: Vec<String> = std::env::var("SPECULA_FONT").into_iter().collect();
        paths.extend(FONT_PATHS.iter().map(|s| s.to_string()));
        for p in &paths {
            if let Ok(bytes) = std::fs::read(p) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return Ok(());
                }
            }
        }
        Err(format!(
            "no TrueType font found (tried {}; set SPECULA_FONT)",
            paths.join(", ")
        ))
    })
    .clone()
    .map_err(Error::invalid)
}

fn pe(e: impl std::fmt::Display) -> Error {
    Error::invalid(format!("plot: {e}"))
}

const W: u32 = 1000;
const H: u32 = 700;

/// Draw with `f` onto a W×H white canvas and write it as a PNG.
fn png(
    path: &Path,
    f: impl FnOnce(&DrawingArea<BitMapBackend, plotters::coord::Shift>) -> Result<()>,
) -> Result<()> {
    let mut buf = vec![255u8; (W * H * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(pe)?;
        f(&root)?;
        root.present().map_err(pe)?;
    }
    crate::output::write_png_rgb8(path, W, H, &buf)
}

/// Range with a margin, for a log axis (both ends > 0).
fn log_range(v: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = v
        .filter(|x| x.is_finite() && *x > 0.0)
        .fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
    if !lo.is_finite() {
        return 1.0..10.0;
    }
    (lo / 1.3)..(hi * 1.3)
}

/// Tick values 1, 2, 5 × 10^k inside `r` (a log axis's own choice skips whole decades).
fn log_ticks(r: &std::ops::Range<f64>) -> Vec<f64> {
    let mut v = Vec::new();
    let mut e = r.start.max(1e-12).log10().floor() as i32;
    while 10f64.powi(e) <= r.end {
        for m in [1.0, 2.0, 5.0] {
            let t = m * 10f64.powi(e);
            if t >= r.start && t <= r.end {
                v.push(t);
            }
        }
        e += 1;
    }
    v
}

fn lin_range(v: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let hi = v.filter(|x| x.is_finite()).fold(0.0f64, f64::max);
    0.0..(hi * 1.1).max(1e-6)
}

const KNOB_COLOURS: &[(&str, RGBColor)] = &[
    ("face_size", RGBColor(31, 119, 180)),
    ("prefilter_samples", RGBColor(255, 127, 14)),
    ("diffuse", RGBColor(44, 160, 44)),
    ("multiscatter", RGBColor(148, 103, 189)),
    ("ibl_direction", RGBColor(127, 127, 127)),
    ("ssaa", RGBColor(140, 86, 75)),
    ("msaa", RGBColor(188, 189, 34)),
    ("ibl_mc_samples", RGBColor(227, 119, 194)),
    ("ibl_fis_samples", RGBColor(23, 190, 207)),
    ("ibl_lights", RGBColor(214, 39, 40)),
    ("quality", RGBColor(0, 0, 0)),
];

/// Time against FLIP for one scene's sweep, its Pareto front and lavapipe.
fn time_vs_error(path: &Path, res: &Results, scene: &str) -> Result<()> {
    let rows: Vec<&Row> = res
        .rows
        .iter()
        .filter(|r| r.section == "sweep" && r.scene == scene && r.knob != "default")
        .filter(|r| r.flip_mean.is_some())
        .collect();
    let gpu = res
        .rows
        .iter()
        .find(|r| r.section == "lavapipe" && r.scene == scene);
    let pts: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| (r.median_ms, r.flip_mean.unwrap_or(f64::NAN)))
        .collect();
    let front = pareto_front(&pts);
    let default = res
        .rows
        .iter()
        .find(|r| r.section == "sweep" && r.scene == scene && r.knob == "default")
        .map(|r| (r.median_ms, r.flip_mean.unwrap_or(f64::NAN)));
    let all = pts
        .iter()
        .copied()
        .chain(gpu.map(|g| (g.median_ms, g.flip_mean.unwrap_or(f64::NAN))));
    // The two-seed floor of the scene's reference: no error below it can be resolved.
    let floor = rows
        .first()
        .and_then(|r| res.reference_of(scene, r.width, r.height))
        .and_then(|r| r.floor_flip.map(|f| (f, r.mean_rel_std_error)));
    let xs = log_range(all.clone().map(|p| p.0));
    let ys = lin_range(all.map(|p| p.1).chain(floor.map(|f| f.0)));
    png(path, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(
                format!("{scene}: frame time against error (one knob at a time)"),
                ("sans-serif", 24),
            )
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(xs.clone().log_scale().with_key_points(log_ticks(&xs)), ys)
            .map_err(pe)?;
        chart
            .configure_mesh()
            .x_desc("median frame ms (log)")
            .y_desc("FLIP mean vs reference")
            .x_label_formatter(&|v| format!("{v}"))
            .draw()
            .map_err(pe)?;
        if let Some((f, noise)) = floor {
            let grey = RGBColor(120, 120, 120);
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(xs.start, f), (xs.end, f)],
                    8,
                    5,
                    grey.stroke_width(2),
                ))
                .map_err(pe)?
                .label(format!(
                    "reference floor (two seeds): FLIP {f:.4}, noise {noise:.4}"
                ))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey));
        }
        let line: Vec<(f64, f64)> = front.iter().map(|&i| pts[i]).collect();
        chart
            .draw_series(LineSeries::new(line, BLACK.stroke_width(2)))
            .map_err(pe)?
            .label("Pareto front")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
        if let Some(d) = default {
            chart
                .draw_series(std::iter::once(
                    EmptyElement::at(d)
                        + Cross::new((0, 0), 9, BLACK.stroke_width(3))
                        + Text::new("default", (10, 4), ("sans-serif", 14)),
                ))
                .map_err(pe)?
                .label("default (every knob at its default)")
                .legend(|(x, y)| Cross::new((x + 10, y), 6, BLACK.stroke_width(3)));
        }
        for (knob, colour) in KNOB_COLOURS {
            let c = *colour;
            let kp: Vec<((f64, f64), String)> = rows
                .iter()
                .zip(&pts)
                .filter(|(r, p)| r.knob == *knob && Some(**p) != default)
                .map(|(r, p)| (*p, r.value.clone()))
                .collect();
            if kp.is_empty() {
                continue;
            }
            chart
                .draw_series(kp.into_iter().map(|(p, v)| {
                    EmptyElement::at(p)
                        + Circle::new((0, 0), 6, c.filled())
                        + Text::new(v, (8, -16), ("sans-serif", 14).into_font().color(&c))
                }))
                .map_err(pe)?
                .label(*knob)
                .legend(move |(x, y)| Circle::new((x + 10, y), 6, c.filled()));
        }
        if let (Some(g), Some(e)) = (gpu, gpu.and_then(|g| g.flip_mean)) {
            chart
                .draw_series(std::iter::once(TriangleMarker::new(
                    (g.median_ms, e),
                    10,
                    RED.filled(),
                )))
                .map_err(pe)?
                .label("lavapipe (default)")
                .legend(|(x, y)| TriangleMarker::new((x + 10, y), 8, RED.filled()));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(pe)?;
        Ok(())
    })
}

/// Median frame ms against `x(row)` for the rows of `section`.
fn time_vs(
    path: &Path,
    res: &Results,
    section: &str,
    title: &str,
    x_desc: &str,
    x: fn(&Row) -> f64,
) -> Result<()> {
    let pts: Vec<(f64, f64)> = res
        .rows
        .iter()
        .filter(|r| r.section == section)
        .map(|r| (x(r), r.median_ms))
        .collect();
    if pts.is_empty() {
        return Ok(());
    }
    let xs = log_range(pts.iter().map(|p| p.0));
    let ys = log_range(pts.iter().map(|p| p.1));
    png(path, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 24))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(
                xs.clone().log_scale().with_key_points(log_ticks(&xs)),
                ys.clone().log_scale().with_key_points(log_ticks(&ys)),
            )
            .map_err(pe)?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc("median frame ms (log)")
            .x_label_formatter(&|v| format!("{v}"))
            .y_label_formatter(&|v| format!("{v}"))
            .draw()
            .map_err(pe)?;
        let c = RGBColor(31, 119, 180);
        chart
            .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
            .map_err(pe)?;
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 6, c.filled())))
            .map_err(pe)?;
        chart
            .draw_series(pts.iter().map(|&(px, py)| {
                EmptyElement::at((px, py))
                    + Text::new(format!("{py:.1} ms"), (8, -18), ("sans-serif", 15))
            }))
            .map_err(pe)?;
        Ok(())
    })
}

/// Write the three plots into `out`.
pub fn write_plots(config: &Config, out: &Path, res: &Results) -> Result<()> {
    ensure_font()?;
    // The first scene's plot keeps the plain name (README and docs show it); every other
    // swept scene gets its own, named after its label.
    for (i, sc) in config.scenes.iter().enumerate() {
        let label = sc.label();
        let name = if i == 0 {
            "time_vs_error.png".to_string()
        } else {
            format!("time_vs_error_{}.png", label.replace(['/', ' '], "_"))
        };
        time_vs_error(&out.join(name), res, &label)?;
    }
    time_vs(
        &out.join("time_vs_triangles.png"),
        res,
        "triangles",
        "spheres grid: frame time against triangles",
        "triangles (log)",
        |r| r.triangles as f64,
    )?;
    time_vs(
        &out.join("time_vs_pixels.png"),
        res,
        "resolution",
        "spheres: frame time against pixels",
        "megapixels (log)",
        |r| r.width as f64 * r.height as f64 / 1e6,
    )?;
    Ok(())
}
