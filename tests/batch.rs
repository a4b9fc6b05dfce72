//! `specula batch`: the frame list, sharding, resume, reproducible files, previews and the
//! errors of bad job files. Images are tiny (at most 64×36) and the image light is prepared
//! at low quality, so that the several processes each test starts stay fast.

use crate::common::{assert_error, temp_dir};
use specula::internals::batch::digest::sha256_hex;
use specula::internals::batch::{jobs, manifest};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

/// The CLI with a per-test image-light cache and no job-array variables from outside.
fn cmd(cache: &Path, args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_specula"));
    c.args(args).env("SPECULA_CACHE_DIR", cache);
    for v in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_COUNT",
        "SLURM_ARRAY_TASK_MIN",
        "SLURM_ARRAY_TASK_STEP",
        "JOB_COMPLETION_INDEX",
    ] {
        c.env_remove(v);
    }
    c
}

fn run(cache: &Path, args: &[&str]) -> Output {
    cmd(cache, args).output().expect("run specula")
}

fn ok(o: &Output) -> String {
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    assert!(o.status.success(), "stdout: {out}\nstderr: {err}");
    assert!(!err.contains("panicked"), "{err}");
    out.into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// Two small TOML scenes (a lit sphere under a uniform sky) for a glob to find.
fn write_scenes(dir: &Path) {
    std::fs::create_dir_all(dir.join("scenes")).unwrap();
    for (name, colour) in [("a", "[0.8, 0.2, 0.2]"), ("b", "[0.2, 0.7, 0.3]")] {
        let text = format!(
            "[camera]\neye = [0.0, 0.5, 3.0]\ntarget = [0.0, 0.0, 0.0]\n\
             [environment]\ncolor = [0.2, 0.3, 0.4]\n\
             [[material]]\nname = \"m\"\nbase_color = {colour}\nroughness = 0.4\n\
             [[mesh]]\nsphere = {{ radius = 1.0, segments = 16, rings = 8 }}\nmaterial = \"m\"\n\
             [[light]]\ntype = \"directional\"\ndirection = [-1.0, -1.0, -1.0]\nintensity = 3.0\n"
        );
        std::fs::write(dir.join("scenes").join(format!("{name}.toml")), text).unwrap();
    }
}

/// A batch of every kind: a turntable (PNG), a camera path (EXR), a glob plus a built-in
/// under an environment override. 7 + 5 + 3 = 15 frames.
const JOBS: &str = r#"
[defaults]
width = 32
height = 18
quality = { ibl_face = 16, ibl_samples = 16 }

[[job]]
name = "turn"
scene = "suzanne"
orbit = { frames = 7, degrees = 360 }

[[job]]
name = "fly"
scene = "scenes/a.toml"
format = "exr"
[job.path]
[[job.path.key]]
frame = 0
eye = [0.0, 0.5, 4.0]
target = [0.0, 0.0, 0.0]
fov = 40.0
[[job.path.key]]
frame = 4
eye = [2.0, 1.5, 2.5]
target = [0.0, 0.2, 0.0]
fov = 30.0

[[job]]
name = "list"
scenes = ["scenes/*.toml", "lights"]
width = 24
environment = { map = "park", intensity = 0.5 }
"#;

/// Every file under `dir` (relative path → bytes), leaving out the shard journals.
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    fn walk(root: &Path, d: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        for e in std::fs::read_dir(d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                if p.file_name().is_some_and(|n| n != "manifest.d") {
                    walk(root, &p, out);
                }
            } else {
                let rel = p.strip_prefix(root).unwrap().to_string_lossy().into_owned();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

fn read_manifest(out: &Path) -> manifest::Manifest {
    serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap()
}

#[test]
fn shards_run_as_separate_processes_make_the_unsharded_batch_bit_for_bit() {
    let d = temp_dir("batch_shards");
    write_scenes(&d);
    let jobs = d.join("jobs.toml");
    std::fs::write(&jobs, JOBS).unwrap();
    let cache = d.join("cache");
    let whole = d.join("whole");
    let text = ok(&run(&cache, &["batch", s(&jobs), "--out", s(&whole)]));
    assert!(
        text.contains("15 rendered, 0 already complete") && text.contains("(complete)"),
        "{text}"
    );
    let expected = files(&whole);
    let frames: Vec<&String> = expected
        .keys()
        .filter(|k| k.ends_with("png") || k.ends_with("exr"))
        .filter(|k| k.starts_with("turn/") || k.starts_with("fly/") || k.starts_with("list/"))
        .collect();
    assert_eq!(frames.len(), 15, "{:?}", expected.keys());
    for f in ["turn/00006.png", "fly/00004.exr", "list/00002.png"] {
        assert!(expected.contains_key(f), "{f} missing");
    }
    // The manifest's hashes are the files'.
    let m = read_manifest(&whole);
    assert!(m.complete && m.frames_done == 15 && m.frames.len() == 15);
    for e in &m.frames {
        let bytes = &expected[&e.spec.file];
        assert_eq!(e.sha256, sha256_hex(bytes), "{}", e.spec.file);
        assert_eq!(e.bytes, bytes.len() as u64);
    }
    assert_eq!(
        m.frames
            .iter()
            .filter(|e| e.spec.job == "list")
            .map(|e| e.spec.scene.as_str())
            .collect::<Vec<_>>(),
        ["scenes/a.toml", "scenes/b.toml", "lights"],
        "glob matches sorted, then the next entry"
    );

    // Four shards, all at once, into another folder.
    let sharded = d.join("sharded");
    let children: Vec<_> = (0..4)
        .map(|i| {
            let shard = format!("{i}/4");
            cmd(
                &cache,
                &["batch", s(&jobs), "--out", s(&sharded), "--shard", &shard],
            )
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start a shard")
        })
        .collect();
    let mut rendered = Vec::new();
    for c in children {
        let text = ok(&c.wait_with_output().unwrap());
        let n: usize = text
            .split(" rendered")
            .next()
            .and_then(|t| t.rsplit(' ').next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("no count in {text}"));
        rendered.push(n);
    }
    assert_eq!(
        rendered,
        [4, 4, 4, 3],
        "interleaved: shard i renders frames i, i+4, ..."
    );
    let got = files(&sharded);
    assert_eq!(
        got.keys().collect::<Vec<_>>(),
        expected.keys().collect::<Vec<_>>(),
        "same files (frames, manifest, contact sheet, previews)"
    );
    for (k, v) in &expected {
        assert!(
            got[k] == *v,
            "{k} differs between sharded and unsharded runs"
        );
    }
    // Each frame is in exactly one shard's journal: frame i of the list in shard i mod 4.
    let batch = jobs::load(&jobs).unwrap();
    for i in 0..4u32 {
        let text =
            std::fs::read_to_string(manifest::journal_path(&sharded, i, 4)).expect("journal");
        let mut mine: Vec<String> = text
            .lines()
            .map(|l| {
                let j: manifest::JournalLine = serde_json::from_str(l).unwrap();
                j.entry.spec.file
            })
            .collect();
        mine.sort();
        let mut want: Vec<String> = batch
            .frames
            .iter()
            .enumerate()
            .filter(|(k, _)| *k as u32 % 4 == i)
            .map(|(_, f)| f.spec.file.clone())
            .collect();
        want.sort();
        assert_eq!(mine, want, "shard {i}");
    }

    // Previews: one thumbnail per frame, an animation per moving job with all its frames.
    let sheet = image::load_from_memory(&expected["contact-sheet.png"]).unwrap();
    assert!(
        sheet.width() > 12 * 24 && sheet.height() > 2 * 18,
        "{sheet:?}"
    );
    for (job, n) in [("turn", 7), ("fly", 5)] {
        let bytes = &expected[&format!("previews/{job}.png")];
        let dec = png::Decoder::new(std::io::Cursor::new(bytes.as_slice()));
        let reader = dec.read_info().unwrap();
        let anim = reader.info().animation_control.expect("an animated PNG");
        assert_eq!(anim.num_frames, n, "{job}");
    }
    assert!(
        !expected.contains_key("previews/list.png"),
        "a scene list does not animate"
    );
}

#[test]
fn a_batch_frame_is_the_file_specula_render_writes() {
    let d = temp_dir("batch_vs_render");
    let cache = d.join("cache");
    let jobs = d.join("jobs.toml");
    std::fs::write(
        &jobs,
        r#"
[defaults]
width = 32
height = 18
quality = { ibl_face = 32, ibl_samples = 32, ibl_diffuse = "sh9" }
[[job]]
name = "still"
scene = "suzanne"
[[job]]
name = "linear"
scene = "suzanne"
format = "exr"
[[job]]
name = "turn"
scene = "suzanne"
orbit = { frames = 3, degrees = 90 }
"#,
    )
    .unwrap();
    let out = d.join("out");
    ok(&run(
        &cache,
        &["batch", s(&jobs), "--out", s(&out), "--quiet"],
    ));
    let quality = [
        "--ibl-face",
        "32",
        "--ibl-samples",
        "32",
        "--ibl-diffuse",
        "sh9",
    ];
    for ext in ["png", "exr"] {
        let r = d.join(format!("render.{ext}"));
        let mut args = vec![
            "render",
            "suzanne",
            "-o",
            s(&r),
            "--width",
            "32",
            "--height",
            "18",
            "--quiet",
        ];
        args.extend(quality);
        ok(&run(&cache, &args));
        let want = std::fs::read(&r).unwrap();
        let job = if ext == "png" { "still" } else { "linear" };
        let got = std::fs::read(out.join(format!("{job}/00000.{ext}"))).unwrap();
        assert!(
            got == want,
            "batch {job}/00000.{ext} differs from `specula render`"
        );
    }
    let still = std::fs::read(out.join("still/00000.png")).unwrap();
    let turn0 = std::fs::read(out.join("turn/00000.png")).unwrap();
    let turn1 = std::fs::read(out.join("turn/00001.png")).unwrap();
    assert!(turn0 == still, "an orbit's frame 0 is the still image");
    assert!(turn1 != still, "the orbit moves the camera");
    let m = read_manifest(&out);
    let e = m
        .frames
        .iter()
        .find(|e| e.spec.file == "turn/00002.png")
        .unwrap();
    assert_eq!(
        e.spec.camera,
        jobs::CameraSpec::Orbit {
            around: jobs::Around::Camera,
            degrees: 60.0
        }
    );
}

/// Lines of a journal that are whole (end with a newline).
fn journal_lines(p: &Path) -> Vec<manifest::JournalLine> {
    let text = std::fs::read_to_string(p).unwrap_or_default();
    let whole = match text.rfind('\n') {
        Some(i) => &text[..=i],
        None => "",
    };
    whole
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

#[cfg(unix)]
fn inode(p: &Path) -> u64 {
    use std::os::unix::fs::MetadataExt;
    std::fs::metadata(p).unwrap().ino()
}

#[cfg(unix)]
#[test]
fn a_killed_shard_restarts_without_redoing_finished_frames() {
    let d = temp_dir("batch_kill");
    let cache = d.join("cache");
    let jobs = d.join("jobs.toml");
    // spheres has 194k triangles: each frame takes a few milliseconds even at 64×36, so
    // the 60 frames of shard 1/2 take long enough to be killed in the middle.
    std::fs::write(
        &jobs,
        "[[job]]\nname = \"spin\"\nscene = \"spheres\"\nwidth = 64\nheight = 36\n\
         quality = { ibl_face = 16, ibl_samples = 16 }\norbit = { frames = 120 }\n",
    )
    .unwrap();
    let out = d.join("out");
    let args = ["batch", s(&jobs), "--out", s(&out), "--shard", "1/2"];
    let journal = manifest::journal_path(&out, 1, 2);
    let mut child = cmd(&cache, &args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while journal_lines(&journal).len() < 3 {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the shard ended before it could be killed"
        );
        assert!(t0.elapsed().as_secs() < 120, "no progress");
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    child.kill().unwrap(); // SIGKILL: no clean-up runs
    child.wait().unwrap();
    let done = journal_lines(&journal);
    assert!(
        done.len() >= 3 && done.len() < 60,
        "killed after {} of 60 frames: not mid-way",
        done.len()
    );
    // No half file under a frame's name: every visible file decodes.
    for e in std::fs::read_dir(out.join("spin")).unwrap().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if !name.starts_with('.') {
            image::open(e.path()).unwrap_or_else(|err| panic!("{name}: {err}"));
        }
    }
    let inodes: Vec<(PathBuf, u64)> = done
        .iter()
        .map(|l| {
            let p = out.join(&l.entry.spec.file);
            let n = inode(&p);
            (p, n)
        })
        .collect();
    // A kill can also cut a journal line short; the restart must cope.
    std::fs::OpenOptions::new()
        .append(true)
        .open(&journal)
        .and_then(|mut f| std::io::Write::write_all(&mut f, b"{\"entry\": {\"job\": \"sp"))
        .unwrap();

    let text = ok(&run(&cache, &args));
    let want = format!(
        "owns 60: {} rendered, {} already complete",
        60 - done.len(),
        done.len()
    );
    assert!(text.contains(&want), "want {want:?} in {text}");
    for (p, n) in &inodes {
        assert_eq!(inode(p), *n, "{} was written again", p.display());
    }
    let leftovers: Vec<String> = std::fs::read_dir(out.join("spin"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
    let m = read_manifest(&out);
    assert_eq!(
        (m.frames_done, m.complete),
        (60, false),
        "shard 0 has not run"
    );
    for e in &m.frames {
        let bytes = std::fs::read(out.join(&e.spec.file)).unwrap();
        assert_eq!(sha256_hex(&bytes), e.sha256, "{}", e.spec.file);
        assert_eq!(e.spec.frame % 2, 1, "shard 1/2 renders the odd frames");
    }
}

#[test]
fn resume_skips_exactly_the_complete_frames_with_unchanged_settings() {
    let d = temp_dir("batch_resume");
    let cache = d.join("cache");
    let jobs = d.join("jobs.toml");
    let text = |w: u32| {
        format!(
            "[[job]]\nname = \"a\"\nscene = \"lights\"\nwidth = 32\nheight = 18\norbit = {{ frames = 3 }}\n\
             [[job]]\nname = \"b\"\nscene = \"lights\"\nwidth = {w}\nheight = 18\norbit = {{ frames = 2 }}\n"
        )
    };
    std::fs::write(&jobs, text(32)).unwrap();
    let out = d.join("out");
    let args = ["batch", s(&jobs), "--out", s(&out)];
    assert!(ok(&run(&cache, &args)).contains("5 rendered, 0 already complete"));
    assert!(ok(&run(&cache, &args)).contains("0 rendered, 5 already complete"));
    // A damaged file (same length, other bytes) is rendered again; so is a deleted one.
    let f = out.join("a/00001.png");
    let mut bytes = std::fs::read(&f).unwrap();
    let n = bytes.len();
    bytes[n - 20] ^= 0xff;
    std::fs::write(&f, &bytes).unwrap();
    std::fs::remove_file(out.join("a/00002.png")).unwrap();
    assert!(ok(&run(&cache, &args)).contains("2 rendered, 3 already complete"));
    // A changed setting changes the job's spec hash: its frames are rendered again.
    std::fs::write(&jobs, text(24)).unwrap();
    assert!(ok(&run(&cache, &args)).contains("2 rendered, 3 already complete"));
    let img = image::open(out.join("b/00001.png")).unwrap();
    assert_eq!(img.width(), 24);
    // `--list` says the same without rendering.
    let list = ok(&run(
        &cache,
        &["batch", s(&jobs), "--out", s(&out), "--list"],
    ));
    assert_eq!(list.lines().count(), 5, "{list}");
    assert!(list.lines().all(|l| l.ends_with("\tdone")), "{list}");
}

#[test]
fn shard_index_and_count_come_from_job_array_variables() {
    let d = temp_dir("batch_env_shard");
    let cache = d.join("cache");
    let jobs = d.join("jobs.toml");
    std::fs::write(
        &jobs,
        "[[job]]\nname = \"t\"\nscene = \"lights\"\norbit = { frames = 10 }\n",
    )
    .unwrap();
    let out = d.join("out");
    let list = |shard: &str, vars: &[(&str, &str)]| {
        let mut c = cmd(
            &cache,
            &[
                "batch",
                s(&jobs),
                "--out",
                s(&out),
                "--list",
                "--shard",
                shard,
            ],
        );
        for (k, v) in vars {
            c.env(k, v);
        }
        ok(&c.output().unwrap())
    };
    let explicit = list("2/3", &[]);
    let frames: Vec<&str> = explicit
        .lines()
        .map(|l| l.split('\t').nth(1).unwrap())
        .collect();
    assert_eq!(frames, ["2", "5", "8"]);
    // Slurm `--array=1-3`: task 3 is index 2 of 3.
    let slurm = [
        ("SLURM_ARRAY_TASK_ID", "3"),
        ("SLURM_ARRAY_TASK_MIN", "1"),
        ("SLURM_ARRAY_TASK_COUNT", "3"),
    ];
    assert_eq!(list("auto", &slurm), explicit);
    assert_eq!(list("auto/3", &[("JOB_COMPLETION_INDEX", "2")]), explicit);
    assert!(!out.exists(), "--list writes nothing");
}

#[test]
fn bad_job_files_are_one_line_errors_with_exit_code_2() {
    let d = temp_dir("batch_bad");
    let cache = d.join("cache");
    let good = "[[job]]\nname = \"j\"\nscene = \"lights\"\n";
    let cases: &[(&str, &str, &[&str])] = &[
        (
            "[[job]]\nname = \"j\"\nscene = \"lights\"\nframez = 3\n",
            "",
            &["jobs.toml", "line 4", "unknown field `framez`"],
        ),
        ("[job]\nname = \"j\"\n", "", &["jobs.toml", "line 1"]),
        (
            "[render]\nx = 1\n",
            "",
            &["jobs.toml", "unknown field `render`"],
        ),
        ("", "", &["jobs.toml", "no [[job]]"]),
        (
            "[[job]]\nname = \"j\"\nscenes = [\"nothing/*.glb\"]\n",
            "",
            &["jobs.toml", "job 'j'", "'nothing/*.glb' matches no file"],
        ),
        (
            "[[job]]\nname = \"j\"\nscene = \"lights\"\norbit = { frames = 0 }\n",
            "",
            &["jobs.toml", "job 'j'", "orbit.frames = 0"],
        ),
        (
            "[[job]]\nname = \"j\"\nscene = \"lights\"\n[job.path]\nframes = 0\n\
             [[job.path.key]]\nframe = 0\neye = [0.0, 0.0, 3.0]\ntarget = [0.0, 0.0, 0.0]\n",
            "",
            &["job 'j'", "path.frames = 0"],
        ),
        (
            "[[job]]\nname = \"j\"\nscene = \"lights\"\n[job.path]\n\
             [[job.path.key]]\nframe = 0\neye = [0.0, 0.0, 3.0]\ntarget = [0.0, 0.0, 3.0]\n",
            "",
            &["job 'j'", "path frame 0", "same point"],
        ),
        (
            "[[job]]\nname = \"j\"\nscene = \"lights\"\nwidth = 100000\n",
            "",
            &["job 'j'", "width = 100000"],
        ),
        (
            "[[job]]\nname = \"j\"\nscene = \"lights\"\nexposure = nan\n",
            "",
            &["job 'j'", "exposure must be finite"],
        ),
        (
            "[[job]]\nname = \"j\"\nscene = \"nope.toml\"\n",
            "",
            &["job 'j'", "nope.toml", "not found"],
        ),
        (
            "[[job]]\nname = \"j\"\nscene = \"lights\"\n[[job]]\nname = \"j\"\nscene = \"lights\"\n",
            "",
            &["job 'j'", "two jobs"],
        ),
        (
            "[[job]]\nname = \"../up\"\nscene = \"lights\"\n",
            "",
            &["job name '../up'"],
        ),
        (
            "[[job]]\nname = \"previews\"\nscene = \"lights\"\n",
            "",
            &["job 'previews'", "reserved"],
        ),
        (
            "[[job]]\nname = \"j\"\nscene = \"lights\"\norbit = { frames = 2 }\n[job.path]\n",
            "",
            &["job 'j'", "either `orbit` or `path`"],
        ),
        (good, "0/0", &["--shard 0/0", "at least 1"]),
        (good, "3/3", &["--shard 3/3", "less than the count 3"]),
        (good, "auto", &["--shard auto", "SLURM_ARRAY_TASK_ID"]),
    ];
    for (i, (text, shard, needles)) in cases.iter().enumerate() {
        let jobs = d.join("jobs.toml");
        std::fs::write(&jobs, text).unwrap();
        let out = d.join(format!("out{i}"));
        let mut args = vec!["batch", s(&jobs), "--out", s(&out)];
        if !shard.is_empty() {
            args.extend(["--shard", shard]);
        }
        assert_error(&run(&cache, &args), needles);
        assert!(
            !out.exists(),
            "case {i}: nothing is written on a bad job file"
        );
    }
    let missing = d.join("missing.toml");
    assert_error(
        &run(&cache, &["batch", s(&missing), "--out", s(&d.join("o"))]),
        &["missing.toml", "not found"],
    );
}

#[test]
fn the_frame_list_is_fixed_by_the_job_file() {
    use jobs::CameraSpec;
    let d = temp_dir("batch_list");
    write_scenes(&d);
    let path = d.join("jobs.toml");
    let a = jobs::parse(JOBS, &path, &d).unwrap();
    let b = jobs::parse(JOBS, &path, &d).unwrap();
    let names: Vec<&str> = a.frames.iter().map(|f| f.spec.file.as_str()).collect();
    assert_eq!(names.len(), 15);
    assert_eq!(&names[..2], ["turn/00000.png", "turn/00001.png"]);
    assert_eq!(names[7], "fly/00000.exr");
    assert_eq!(names[14], "list/00002.png");
    let hashes: Vec<&str> = a.frames.iter().map(|f| f.spec_sha256.as_str()).collect();
    assert_eq!(
        hashes,
        b.frames
            .iter()
            .map(|f| f.spec_sha256.as_str())
            .collect::<Vec<_>>(),
        "the same file gives the same specs"
    );
    let unique: std::collections::BTreeSet<&&str> = hashes.iter().collect();
    assert_eq!(unique.len(), 15, "every frame's spec differs");
    // Defaults apply, jobs override them.
    assert_eq!(a.frames[0].spec.settings.width, Some(32));
    assert_eq!(a.frames[14].spec.settings.width, Some(24));
    assert_eq!(a.frames[14].spec.settings.quality.ibl_face, 16);
    // The path passes through its keys; a bundled map is found by name.
    let CameraSpec::Path { eye, fov, .. } = &a.frames[11].spec.camera else {
        panic!("a path frame");
    };
    assert_eq!((*eye, *fov), ([2.0, 1.5, 2.5], Some(30.0)));
    let map = a.frames[14].env_map.as_ref().unwrap();
    assert!(map.ends_with("env/park.exr") && map.is_file(), "{map:?}");
}

/// The start of every chunk of a single-part EXR, read from its offset table.
fn exr_chunk_offsets(bytes: &[u8]) -> Vec<u64> {
    let mut i = 8; // magic + version
    let mut chunks = None;
    let cstr = |i: &mut usize| {
        let start = *i;
        while bytes[*i] != 0 {
            *i += 1;
        }
        *i += 1;
        String::from_utf8_lossy(&bytes[start..*i - 1]).into_owned()
    };
    let (mut w, mut h, mut tile) = (0u64, 0u64, 0u64);
    loop {
        let name = cstr(&mut i);
        if name.is_empty() {
            break;
        }
        let _ty = cstr(&mut i);
        let size = u32::from_le_bytes(bytes[i..i + 4].try_into().unwrap()) as usize;
        i += 4;
        let v = &bytes[i..i + size];
        let int = |k: usize| i32::from_le_bytes(v[k..k + 4].try_into().unwrap()) as i64;
        match name.as_str() {
            "dataWindow" => {
                w = (int(8) - int(0) + 1) as u64;
                h = (int(12) - int(4) + 1) as u64;
            }
            "tiles" => tile = u32::from_le_bytes(v[0..4].try_into().unwrap()) as u64,
            "chunkCount" => chunks = Some(int(0) as u64),
            _ => {}
        }
        i += size;
    }
    let n = chunks.unwrap_or_else(|| w.div_ceil(tile) * h.div_ceil(tile));
    (0..n as usize)
        .map(|k| u64::from_le_bytes(bytes[i + 8 * k..i + 8 * k + 8].try_into().unwrap()))
        .collect()
}

#[test]
fn exr_files_are_byte_reproducible_also_when_written_concurrently() {
    let d = temp_dir("batch_exr_bytes");
    // 300×200: 5×4 tiles of 64², each with its own content, so tiles compress to different
    // sizes in different times (what reordered them before).
    let (w, h) = (300u32, 200u32);
    let mut rng = crate::common::Rng(7);
    let px: Vec<glam::Vec3> = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let smooth = ((x / 64 + y / 64) % 3) as f32;
            if (x / 64 + 2 * (y / 64)) % 4 == 0 {
                glam::Vec3::splat(smooth)
            } else {
                glam::Vec3::new(rng.f32() * 4.0, rng.f32(), smooth)
            }
        })
        .collect();
    let write = |name: String| {
        let p = d.join(name);
        specula::internals::output::write_exr(&p, w, h, &px).unwrap();
        std::fs::read(&p).unwrap()
    };
    let first = write("0.exr".into());
    let offsets = exr_chunk_offsets(&first);
    assert_eq!(offsets.len(), 20);
    assert!(
        offsets.windows(2).all(|p| p[0] < p[1]),
        "tiles stored in index order: {offsets:?}"
    );
    let mut all = Vec::new();
    for k in 1..4 {
        all.push(write(format!("seq{k}.exr")));
    }
    std::thread::scope(|sc| {
        let handles: Vec<_> = (0..4)
            .map(|t| {
                let write = &write;
                sc.spawn(move || {
                    (0..3)
                        .map(|k| write(format!("par{t}-{k}.exr")))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        for hd in handles {
            all.extend(hd.join().unwrap());
        }
    });
    assert_eq!(all.len(), 15);
    for (k, b) in all.iter().enumerate() {
        assert!(*b == first, "write {k} differs from the first");
    }
    let (rw, rh, back, _) = specula::internals::output::read_image(d.join("0.exr")).unwrap();
    assert_eq!((rw, rh), (w, h));
    assert!(back == px, "the pixels read back are the pixels written");

    // The CLI too: four `specula render` processes at once write one file's bytes.
    let cache = d.join("cache");
    let children: Vec<_> = (0..4)
        .map(|i| {
            let o = d.join(format!("render{i}.exr"));
            cmd(
                &cache,
                &[
                    "render",
                    "lights",
                    "-o",
                    s(&o),
                    "--width",
                    "256",
                    "--height",
                    "144",
                    "--quiet",
                ],
            )
            .spawn()
            .unwrap()
        })
        .collect();
    for mut c in children {
        assert!(c.wait().unwrap().success());
    }
    let r0 = std::fs::read(d.join("render0.exr")).unwrap();
    for i in 1..4 {
        let ri = std::fs::read(d.join(format!("render{i}.exr"))).unwrap();
        assert!(ri == r0, "render{i}.exr differs from render0.exr");
    }
}

#[test]
fn the_documented_example_job_file_is_valid() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/batch.toml");
    let b = jobs::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let counts: Vec<(&str, usize)> = b.jobs.iter().map(|j| (j.name.as_str(), j.count)).collect();
    assert_eq!(
        counts,
        [
            ("suzanne-turntable", 120),
            ("spheres-flyby", 48),
            ("models", 16)
        ],
        "docs/batch.toml says 120 + 48 + 16 frames"
    );
}

/// A scene that asks for another geometry term gets its image light built for that term
/// (the DFG table depends on it): the batch frame is `specula render`'s, bit for bit.
#[test]
fn a_scene_with_its_own_geometry_term_renders_as_specula_render_does() {
    let d = temp_dir("batch_geometry");
    let cache = d.join("cache");
    let studio = specula::internals::assets::root().join("env/studio.exr");
    let scene = d.join("smith.toml");
    std::fs::write(
        &scene,
        format!(
            "[camera]\neye = [0.0, 0.5, 3.0]\ntarget = [0.0, 0.0, 0.0]\n\
             [render]\ngeometry = \"smith\"\n\
             [environment]\nmap = \"{}\"\n\
             [[material]]\nname = \"m\"\nbase_color = [0.9, 0.9, 0.9]\nmetallic = 1.0\nroughness = 0.5\n\
             [[mesh]]\nsphere = {{ radius = 1.0, segments = 16, rings = 8 }}\nmaterial = \"m\"\n",
            studio.display()
        ),
    )
    .unwrap();
    let jobs = d.join("jobs.toml");
    std::fs::write(
        &jobs,
        format!(
            "[defaults]\nwidth = 32\nheight = 18\nquality = {{ ibl_face = 16, ibl_samples = 16 }}\n\
             [[job]]\nname = \"g\"\nscene = \"{}\"\n",
            scene.display()
        ),
    )
    .unwrap();
    let out = d.join("out");
    ok(&run(
        &cache,
        &["batch", s(&jobs), "--out", s(&out), "--quiet"],
    ));
    let r = d.join("render.png");
    ok(&run(
        &cache,
        &[
            "render",
            s(&scene),
            "-o",
            s(&r),
            "--width",
            "32",
            "--height",
            "18",
            "--quiet",
            "--ibl-face",
            "16",
            "--ibl-samples",
            "16",
        ],
    ));
    let got = std::fs::read(out.join("g/00000.png")).unwrap();
    assert!(
        got == std::fs::read(&r).unwrap(),
        "batch frame differs from `specula render`"
    );
}
