//! The report files: `results.csv` (every row), `results.md` (Markdown tables) and
//! `summary.json` (CPU against lavapipe per scene and size, machine info).

use super::plot::pareto_front;
use super::{Config, Results, Row};
use crate::error::{Error, Result};
use crate::output::write_atomic;
use serde_json::{Value, json};
use std::fmt::Write as _;
use std::path::Path;

/// The CSV header (the columns of [`Row`]).
pub const CSV_HEADER: &str = "section,scene,knob,value,backend,width,height,threads,triangles,runs,median_ms,min_ms,max_ms,render_ms,readback_ms,prepare_ms,flip_mean,relmse,psnr";

fn opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.6}")).unwrap_or_default()
}

fn field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// The rows as CSV.
pub fn csv(rows: &[Row]) -> String {
    let mut s = String::from(CSV_HEADER);
    s.push('\n');
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{:.4},{:.4},{:.4},{},{},{},{},{},{}",
            field(&r.section),
            field(&r.scene),
            field(&r.knob),
            field(&r.value),
            field(&r.backend),
            r.width,
            r.height,
            r.threads,
            r.triangles,
            r.runs,
            r.median_ms,
            r.min_ms,
            r.max_ms,
            opt(r.render_ms),
            opt(r.readback_ms),
            opt(r.prepare_ms),
            opt(r.flip_mean),
            opt(r.relmse),
            opt(r.psnr)
        );
    }
    s
}

/// Read rows back from [`csv`] output (for `specula bench --replot`). Fields are never
/// quoted by this bench's own rows except the adapter-free scene names, so a plain split is
/// used; a malformed line is an error naming its number.
pub fn parse_csv(text: &str) -> Result<Vec<Row>> {
    let mut lines = text.lines();
    if lines.next() != Some(CSV_HEADER) {
        return Err(Error::invalid(
            "results.csv: not a specula bench CSV (header differs)",
        ));
    }
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate().filter(|(_, l)| !l.is_empty()) {
        let f: Vec<&str> = line.split(',').collect();
        let bad = || Error::invalid(format!("results.csv line {}: malformed", i + 2));
        if f.len() != CSV_HEADER.split(',').count() {
            return Err(bad());
        }
        let num = |s: &str| s.parse::<f64>().map_err(|_| bad());
        let opt = |s: &str| {
            if s.is_empty() {
                Ok(None)
            } else {
                s.parse::<f64>().map(Some).map_err(|_| bad())
            }
        };
        rows.push(Row {
            section: f[0].into(),
            scene: f[1].into(),
            knob: f[2].into(),
            value: f[3].into(),
            backend: f[4].into(),
            width: f[5].parse().map_err(|_| bad())?,
            height: f[6].parse().map_err(|_| bad())?,
            threads: f[7].parse().map_err(|_| bad())?,
            triangles: f[8].parse().map_err(|_| bad())?,
            runs: f[9].parse().map_err(|_| bad())?,
            median_ms: num(f[10])?,
            min_ms: num(f[11])?,
            max_ms: num(f[12])?,
            render_ms: opt(f[13])?,
            readback_ms: opt(f[14])?,
            prepare_ms: opt(f[15])?,
            flip_mean: opt(f[16])?,
            relmse: opt(f[17])?,
            psnr: opt(f[18])?,
        });
    }
    Ok(rows)
}

/// Machine facts for the report: CPU model, logical cores, UTC date.
#[derive(Clone, Debug)]
pub struct Machine {
    pub cpu: String,
    pub cores: usize,
    pub date: String,
}

impl Machine {
    pub fn detect() -> Self {
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|s| {
                s.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split_once(':'))
                    .map(|(_, v)| v.trim().to_string())
            })
            .unwrap_or_else(|| "unknown".into());
        let cores = std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1);
        Self {
            cpu,
            cores,
            date: utc_now(),
        }
    }
}

/// The current UTC time as `YYYY-MM-DD HH:MM UTC`.
pub fn utc_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02} UTC",
        rem / 3600,
        (rem % 3600) / 60
    )
}

fn f2(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.2}")).unwrap_or_else(|| "–".into())
}

fn f4(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.4}")).unwrap_or_else(|| "–".into())
}

/// CPU (`section` rows with backend cpu) and lavapipe rows of the same scene and size.
struct Pair<'a> {
    cpu: &'a Row,
    gpu: Option<&'a Row>,
}

fn pairs<'a>(rows: &'a [Row], cpu_section: &str, gpu_section: &str) -> Vec<Pair<'a>> {
    rows.iter()
        .filter(|r| r.section == cpu_section && r.backend == "cpu" && r.knob == "default")
        .map(|cpu| Pair {
            cpu,
            gpu: rows.iter().find(|g| {
                g.section == gpu_section
                    && g.backend == "lavapipe"
                    && g.scene == cpu.scene
                    && (g.width, g.height) == (cpu.width, cpu.height)
            }),
        })
        .collect()
}

/// The speed-up of the CPU: lavapipe frame ms ÷ CPU frame ms.
fn speedup(p: &Pair) -> Option<f64> {
    p.gpu.map(|g| g.median_ms / p.cpu.median_ms)
}

fn pair_json(p: &Pair) -> Value {
    json!({
        "scene": p.cpu.scene,
        "width": p.cpu.width,
        "height": p.cpu.height,
        "cpu_median_ms": p.cpu.median_ms,
        "cpu_flip_mean": p.cpu.flip_mean,
        "lavapipe_median_ms": p.gpu.map(|g| g.median_ms),
        "lavapipe_render_ms": p.gpu.and_then(|g| g.render_ms),
        "lavapipe_readback_ms": p.gpu.and_then(|g| g.readback_ms),
        "lavapipe_flip_mean": p.gpu.and_then(|g| g.flip_mean),
        "speedup": speedup(p),
    })
}

/// The headline verdicts: (statement, met) for ≥ 5× faster, ≤ equal error, ≤ 16 ms.
pub fn headline_targets(res: &Results) -> Vec<(String, Option<bool>)> {
    let Some(p) = pairs(&res.rows, "headline", "headline").into_iter().next() else {
        return Vec::new();
    };
    let c = p.cpu;
    let mut v = Vec::new();
    let what = format!("{} {}x{}", c.scene, c.width, c.height);
    match (p.gpu, speedup(&p)) {
        (Some(g), Some(s)) => {
            v.push((
                format!(
                    "{what}: CPU {:.2} ms, lavapipe {:.2} ms (render {} + readback {}): {s:.2}× (target ≥ 5×)",
                    c.median_ms,
                    g.median_ms,
                    f2(g.render_ms),
                    f2(g.readback_ms)
                ),
                Some(s >= 5.0),
            ));
            let met = match (c.flip_mean, g.flip_mean) {
                (Some(a), Some(b)) => Some(a <= b),
                _ => None,
            };
            v.push((
                format!(
                    "{what}: FLIP mean CPU {} vs lavapipe {} (target: CPU ≤ lavapipe)",
                    f4(c.flip_mean),
                    f4(g.flip_mean)
                ),
                met,
            ));
        }
        _ => v.push((
            format!("{what}: lavapipe not measured ({})", res.gpu_note),
            None,
        )),
    }
    v.push((
        format!(
            "{what}: CPU {:.2} ms per frame (target ≤ 16 ms)",
            c.median_ms
        ),
        Some(c.median_ms <= 16.0),
    ));
    // Issue #16's targets at the headline size: 4× MSAA's cost and error, `high`'s error
    // at ≤ 3× the default frame.
    for r in headline_settings(res, c) {
        let ratio = r.median_ms / c.median_ms;
        let (name, cost_max, flip_max) = match r.knob.as_str() {
            "msaa" => ("4× MSAA", 1.5, 0.05),
            _ => ("--quality high", 3.0, 0.03),
        };
        v.push((
            format!(
                "{what}: {name} {:.2} ms = {ratio:.2}× the default frame (target ≤ {cost_max}×)",
                r.median_ms
            ),
            Some(ratio <= cost_max),
        ));
        v.push((
            format!(
                "{what}: {name} FLIP mean {} (target ≤ {flip_max})",
                f4(r.flip_mean)
            ),
            r.flip_mean.map(|f| f <= flip_max),
        ));
    }
    v
}

/// The headline's CPU rows at other settings than the default (4× MSAA, `high`).
fn headline_settings<'a>(res: &'a Results, c: &Row) -> impl Iterator<Item = &'a Row> {
    let (scene, size) = (c.scene.clone(), (c.width, c.height));
    res.rows.iter().filter(move |r| {
        r.section == "headline"
            && r.backend == "cpu"
            && r.knob != "default"
            && r.scene == scene
            && (r.width, r.height) == size
    })
}

/// The headline's error table: CPU and lavapipe against the headline's own reference (at
/// the headline size, 1080p in the full run), with that reference's noise and two-seed
/// floor beside the figures, so that an error can be read against what the reference can
/// resolve. Empty when there is no headline.
pub fn headline_errors(res: &Results) -> String {
    let Some(p) = pairs(&res.rows, "headline", "headline").into_iter().next() else {
        return String::new();
    };
    let c = p.cpu;
    let mut s = format!(
        "## Headline error ({} {}x{})\n\n",
        c.scene, c.width, c.height
    );
    match res.reference_of(&c.scene, c.width, c.height) {
        Some(r) => {
            let _ = writeln!(
                s,
                "Against the path-traced reference at the same size: {} spp, mean relative standard error {:.4}, two-seed FLIP floor {}.\n",
                r.spp,
                r.mean_rel_std_error,
                f4(r.floor_flip)
            );
        }
        None => s.push_str("Reference: not recorded.\n\n"),
    }
    s.push_str("| renderer | median ms | FLIP mean | FLIP mean − floor | relMSE | PSNR dB |\n|---|---|---|---|---|---|\n");
    let floor = res
        .reference_of(&c.scene, c.width, c.height)
        .and_then(|r| r.floor_flip);
    let above = |f: Option<f64>| match (f, floor) {
        (Some(f), Some(fl)) => format!("{:.4}", f - fl),
        _ => "–".into(),
    };
    let named = |r: &Row| match r.knob.as_str() {
        "msaa" => format!("CPU, {}× MSAA", r.value),
        _ => format!("CPU, --{} {}", r.knob, r.value),
    };
    let rows = std::iter::once(("CPU".to_string(), c))
        .chain(p.gpu.map(|g| ("lavapipe".to_string(), g)))
        .chain(headline_settings(res, c).map(|r| (named(r), r)));
    for (name, r) in rows {
        let _ = writeln!(
            s,
            "| {name} | {:.2} | {} | {} | {} | {} |",
            r.median_ms,
            f4(r.flip_mean),
            above(r.flip_mean),
            f4(r.relmse),
            f2(r.psnr)
        );
    }
    s.push('\n');
    s
}

/// The mean relative standard error and the two-seed FLIP floor of the reference `r`'s
/// error was measured against (at the error size: [`Results::reference_of`]), formatted;
/// "–" where there is none.
fn ref_noise_floor(res: &Results, r: &Row) -> (String, String) {
    match res.reference_of(&r.scene, r.width, r.height) {
        Some(x) => (f4(Some(x.mean_rel_std_error)), f4(x.floor_flip)),
        None => ("–".into(), "–".into()),
    }
}

fn verdict(m: Option<bool>) -> &'static str {
    match m {
        Some(true) => "met",
        Some(false) => "not met",
        None => "not measured",
    }
}

/// The Markdown report.
pub fn markdown(config: &Config, machine: &Machine, command_line: &str, res: &Results) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# specula bench{}\n",
        if config.quick { " --quick" } else { "" }
    );
    let _ = writeln!(s, "- command: `{command_line}`");
    let _ = writeln!(s, "- date: {}", machine.date);
    let _ = writeln!(
        s,
        "- CPU: {} ({} logical cores)",
        machine.cpu, machine.cores
    );
    let _ = writeln!(s, "- {}", res.gpu_note);
    let _ = writeln!(
        s,
        "- bench size {}x{}, {} timed runs per measurement (median; min–max in the CSV); frame time = `Stats::total()` (transform + setup/bin + tiles + downsample), image-light preparation not included (its own column; from the disk cache when already built)",
        config.width, config.height, config.runs
    );
    let (ew, eh) = config.error_dims();
    let at = if (ew, eh) == (config.width, config.height) {
        "of the timed frame".to_string()
    } else {
        format!(
            "measured at {ew}x{eh} (each setting rendered once more there, CPU and lavapipe; the timing stays at {}x{})",
            config.width, config.height
        )
    };
    let _ = writeln!(
        s,
        "- error: FLIP mean, relMSE, PSNR of the linear frame against a path-traced reference with visibility off (the integral the rasterizer approximates), {at}; each error is printed with its reference's mean relative standard error and two-seed FLIP floor; shadow maps are off in every row (CPU and lavapipe), though `specula render` draws them by default\n"
    );

    s.push_str("## Targets (headline)\n\n");
    let t = headline_targets(res);
    if t.is_empty() {
        s.push_str("No headline run.\n\n");
    }
    for (line, met) in t {
        let _ = writeln!(s, "- {line}: **{}**", verdict(met));
    }
    s.push('\n');
    s.push_str(&headline_errors(res));

    s.push_str("## References\n\nPath traced, visibility off. With a noise target the reference is the sample-weighted mean of two seeds, each rendered to √2 × the target (spp: both seeds together; noise: of the mean). The floor is the FLIP mean between the two seeds: no error measured against the reference can be trusted below it (the mean is √2 × less noisy than either seed, so the floor over-states its share).\n\n| scene | size | spp | noise target | mean rel. std. error | two-seed FLIP floor | render |\n|---|---|---|---|---|---|---|\n");
    for r in &res.refs {
        let _ = writeln!(
            s,
            "| {} | {}x{} | {} | {} | {:.4} | {} | {} |",
            r.scene,
            r.width,
            r.height,
            r.spp,
            r.noise_target.map_or_else(|| "-".into(), |t| t.to_string()),
            r.mean_rel_std_error,
            r.floor_flip
                .map_or_else(|| "-".into(), |f| format!("{f:.4}")),
            r.seconds
                .map(|x| format!("{x:.1} s"))
                .unwrap_or_else(|| "cached".into())
        );
    }
    s.push('\n');

    s.push_str("## Quality sweep (one knob at a time from the defaults)\n\n");
    s.push_str("| scene | knob | value | median ms | prepare ms | FLIP mean | ref. noise | ref. floor | relMSE | PSNR dB | Pareto |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
    let mut scenes: Vec<&str> = Vec::new();
    for r in res.rows.iter().filter(|r| r.section == "sweep") {
        if !scenes.contains(&r.scene.as_str()) {
            scenes.push(&r.scene);
        }
    }
    for sc in &scenes {
        let rows: Vec<&Row> = res
            .rows
            .iter()
            .filter(|r| r.section == "sweep" && r.scene == *sc && r.knob != "default")
            .collect();
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .map(|r| (r.median_ms, r.flip_mean.unwrap_or(f64::INFINITY)))
            .collect();
        let front = pareto_front(&pts);
        for (i, r) in rows.iter().enumerate() {
            let (noise, floor) = ref_noise_floor(res, r);
            let _ = writeln!(
                s,
                "| {} | {} | {} | {:.2} | {} | {} | {noise} | {floor} | {} | {} | {} |",
                r.scene,
                r.knob,
                r.value,
                r.median_ms,
                f2(r.prepare_ms),
                f4(r.flip_mean),
                f4(r.relmse),
                f2(r.psnr),
                if front.contains(&i) { "yes" } else { "" }
            );
        }
    }
    s.push('\n');

    let skips: Vec<&Row> = res.rows.iter().filter(|r| r.section == "skips").collect();
    if !skips.is_empty() {
        s.push_str("## Skips (frame time with the skip on and off, same run)\n\n| scene | skip | on ms | off ms | off ÷ on |\n|---|---|---|---|---|\n");
        let mut i = 0;
        while i + 1 < skips.len() {
            let (a, b) = (skips[i], skips[i + 1]);
            let (on, off) = (a, b);
            let _ = writeln!(
                s,
                "| {} | {} | {:.2} | {:.2} | {:.2} |",
                on.scene,
                if on.knob == "all" {
                    "all (ALL_SKIPS vs NO_SKIPS)"
                } else {
                    &on.knob
                },
                on.median_ms,
                off.median_ms,
                off.median_ms / on.median_ms
            );
            i += 2;
        }
        s.push('\n');
    }

    s.push_str("## CPU against lavapipe (default quality)\n\n");
    let _ = writeln!(s, "{}\n", res.gpu_note);
    s.push_str("| scene | size | CPU ms | CPU FLIP | lavapipe render ms | readback ms | lavapipe ms | lavapipe FLIP | ref. noise | ref. floor | speed-up (lavapipe ÷ CPU) |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
    let mut all = pairs(&res.rows, "sweep", "lavapipe");
    all.extend(pairs(&res.rows, "headline", "headline"));
    for p in &all {
        let (noise, floor) = ref_noise_floor(res, p.cpu);
        let _ = writeln!(
            s,
            "| {} | {}x{} | {:.2} | {} | {} | {} | {} | {} | {noise} | {floor} | {} |",
            p.cpu.scene,
            p.cpu.width,
            p.cpu.height,
            p.cpu.median_ms,
            f4(p.cpu.flip_mean),
            f2(p.gpu.and_then(|g| g.render_ms)),
            f2(p.gpu.and_then(|g| g.readback_ms)),
            f2(p.gpu.map(|g| g.median_ms)),
            f4(p.gpu.and_then(|g| g.flip_mean)),
            speedup(p)
                .map(|x| format!("{x:.2}×"))
                .unwrap_or_else(|| "–".into())
        );
    }
    s.push('\n');

    let large = pairs(&res.rows, "large", "large");
    if let Some(p) = large.first() {
        let _ = writeln!(
            s,
            "## Every scene at {}x{} (default quality)\n\nFrame times only: the error against references is the bench size's table above (and the headline's at 1080p); the last column is lavapipe's FLIP mean against the CPU's frame, i.e. how well the two agree.\n\n| scene | CPU ms | lavapipe render ms | readback ms | lavapipe ms | speed-up (lavapipe ÷ CPU) | lavapipe vs CPU FLIP |\n|---|---|---|---|---|---|---|",
            p.cpu.width, p.cpu.height
        );
        for p in &large {
            let _ = writeln!(
                s,
                "| {} | {:.2} | {} | {} | {} | {} | {} |",
                p.cpu.scene,
                p.cpu.median_ms,
                f2(p.gpu.and_then(|g| g.render_ms)),
                f2(p.gpu.and_then(|g| g.readback_ms)),
                f2(p.gpu.map(|g| g.median_ms)),
                speedup(p)
                    .map(|x| format!("{x:.2}×"))
                    .unwrap_or_else(|| "–".into()),
                f4(p.gpu.and_then(|g| g.flip_mean)),
            );
        }
        s.push('\n');
    }

    for (section, title) in [
        ("triangles", "Frame time against triangles (spheres grid)"),
        ("resolution", "Frame time against resolution (spheres)"),
        ("threads", "Frame time against threads (spheres)"),
    ] {
        let rows: Vec<&Row> = res.rows.iter().filter(|r| r.section == section).collect();
        if rows.is_empty() {
            continue;
        }
        let _ = writeln!(
            s,
            "## {title}\n\n| {section} | size | triangles | threads | median ms | min ms | max ms |\n|---|---|---|---|---|---|---|"
        );
        for r in rows {
            let _ = writeln!(
                s,
                "| {} | {}x{} | {} | {} | {:.2} | {:.2} | {:.2} |",
                r.value, r.width, r.height, r.triangles, r.threads, r.median_ms, r.min_ms, r.max_ms
            );
        }
        s.push('\n');
    }

    if !res.notes.is_empty() {
        s.push_str("## Notes\n\n");
        for n in &res.notes {
            let _ = writeln!(s, "- {n}");
        }
    }
    s
}

/// `summary.json`.
pub fn summary(config: &Config, machine: &Machine, command_line: &str, res: &Results) -> Value {
    let scenes: Vec<Value> = pairs(&res.rows, "sweep", "lavapipe")
        .iter()
        .map(pair_json)
        .collect();
    let headline: Vec<Value> = pairs(&res.rows, "headline", "headline")
        .iter()
        .map(pair_json)
        .collect();
    let targets: Vec<Value> = headline_targets(res)
        .into_iter()
        .map(|(what, met)| json!({ "target": what, "met": met }))
        .collect();
    let refs: Vec<Value> = res
        .refs
        .iter()
        .map(|r| {
            json!({
                "scene": r.scene, "width": r.width, "height": r.height, "spp": r.spp,
                "mean_rel_std_error": r.mean_rel_std_error,
                "noise_target": r.noise_target, "floor_flip": r.floor_flip,
                "path": r.path.display().to_string(),
            })
        })
        .collect();
    json!({
        "machine": {
            "cpu": machine.cpu,
            "cores": machine.cores,
            "date": machine.date,
            "command_line": command_line,
        },
        "quick": config.quick,
        "bench_size": [config.width, config.height],
        "error_size": [config.error_dims().0, config.error_dims().1],
        "runs": config.runs,
        "lavapipe": res.gpu_note,
        "scenes": scenes,
        "headline": headline,
        "large": pairs(&res.rows, "large", "large").iter().map(pair_json).collect::<Vec<Value>>(),
        "targets": targets,
        "references": refs,
    })
}

/// Write `results.csv`, `results.md` and `summary.json` into `out`.
pub fn write_all(config: &Config, out: &Path, command_line: &str, res: &Results) -> Result<()> {
    let machine = Machine::detect();
    write_atomic(&out.join("results.csv"), csv(&res.rows).as_bytes())?;
    write_atomic(
        &out.join("results.md"),
        markdown(config, &machine, command_line, res).as_bytes(),
    )?;
    let json = serde_json::to_string_pretty(&summary(config, &machine, command_line, res))
        .map_err(|e| Error::invalid(format!("summary.json: {e}")))?;
    write_atomic(&out.join("summary.json"), json.as_bytes())?;
    Ok(())
}
