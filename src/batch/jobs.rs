//! The job file: what a batch renders, read and checked before anything is rendered.
//!
//! Takes: a TOML job file (format in `docs/batch.md`): optional `[defaults]`, then one
//! `[[job]]` per output folder, each with a scene (`scene`, or `scenes` — names, paths and
//! glob patterns), an optional camera move (`orbit` or `path`) and optional overrides of
//! size, format, exposure, tone map, `quality` and `environment`. Produces: a [`Batch`],
//! the flat, ordered list of every frame with its [`FrameSpec`] (the frame's identity,
//! `job` + `frame`, and everything that decides its pixels) and that spec's hash.
//!
//! Why a flat list fixed by the file alone: a frame's identity and output name
//! (`<job>/<frame:05>.<ext>`) must not depend on which shard or process renders it, so the
//! list is built the same way everywhere (jobs in file order, a job's scenes in list order
//! with each glob's matches sorted, then camera frames) and shards pick from it. Every
//! mistake (unknown key, empty glob, zero frames, bad values) is found here, as one error
//! line naming the job file, before the first frame is rendered.

use super::camera::{self, Interpolation, Key, PathPoint};
use super::digest::sha256_hex;
use crate::error::{Error, Result};
use crate::scene::{self, Tonemap, builtin};
use glam::Vec3;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// At most this many frames in one batch (a typo such as `frames = 1200000` is refused
/// before a list of that size is built).
pub const MAX_FRAMES: usize = 1_000_000;

/// Names inside the output directory that a job may not take for its folder.
pub const RESERVED_NAMES: [&str; 4] = [
    "manifest.d",
    "manifest.json",
    "previews",
    "contact-sheet.png",
];

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileJobs {
    #[serde(default)]
    defaults: FileSettings,
    #[serde(default, rename = "job")]
    jobs: Vec<FileJob>,
}

/// The overrides a job (or `[defaults]`) may set.
#[derive(Deserialize, Default, Clone)]
#[serde(deny_unknown_fields)]
struct FileSettings {
    width: Option<u32>,
    height: Option<u32>,
    format: Option<String>,
    exposure: Option<f32>,
    tonemap: Option<String>,
    quality: Option<FileQuality>,
    environment: Option<FileEnv>,
}

#[derive(Deserialize, Default, Clone)]
#[serde(deny_unknown_fields)]
struct FileQuality {
    ssaa: Option<u32>,
    msaa: Option<u32>,
    ibl_mc: Option<u32>,
    ibl_face: Option<u32>,
    ibl_samples: Option<u32>,
    ibl_mips: Option<u32>,
    ibl_diffuse: Option<String>,
    ibl_multiscatter: Option<bool>,
}

#[derive(Deserialize, Default, Clone)]
#[serde(deny_unknown_fields)]
struct FileEnv {
    map: Option<String>,
    color: Option<[f32; 3]>,
    intensity: Option<f32>,
    rotation_y: Option<f32>,
    background: Option<bool>,
    lighting: Option<bool>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileJob {
    name: String,
    scene: Option<String>,
    scenes: Option<Vec<String>>,
    orbit: Option<FileOrbit>,
    path: Option<FilePath>,
    width: Option<u32>,
    height: Option<u32>,
    format: Option<String>,
    exposure: Option<f32>,
    tonemap: Option<String>,
    quality: Option<FileQuality>,
    environment: Option<FileEnv>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileOrbit {
    frames: u32,
    #[serde(default = "full_turn")]
    degrees: f64,
    #[serde(default)]
    start: f64,
    around: Option<String>,
}
fn full_turn() -> f64 {
    360.0
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FilePath {
    frames: Option<u32>,
    interpolate: Option<String>,
    #[serde(default, rename = "key")]
    keys: Vec<FileKey>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileKey {
    frame: u32,
    eye: [f32; 3],
    target: [f32; 3],
    fov: Option<f32>,
    up: Option<[f32; 3]>,
}

/// What an orbit turns around.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Around {
    /// The scene's camera (for a model file without a camera: the one framing the model).
    Camera,
    /// A camera framing the meshes' bounding sphere (`scene::default_camera_for`).
    Model,
}

/// The camera of one frame, as the job file asks for it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "move", rename_all = "lowercase")]
pub enum CameraSpec {
    /// The scene's own camera.
    Scene,
    /// The `around` camera turned by `degrees` about the vertical through its target.
    Orbit { around: Around, degrees: f64 },
    /// A point of a camera path (fov `None`: the scene camera's).
    Path {
        eye: [f32; 3],
        target: [f32; 3],
        up: [f32; 3],
        fov: Option<f32>,
    },
}

/// Image-light and sampling knobs of a frame, with the defaults filled in.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quality {
    pub ssaa: u32,
    /// Multisampling, 1, 4 or 8 (left out of the manifest when 1, so older manifests match).
    #[serde(default = "msaa_one", skip_serializing_if = "is_msaa_one")]
    pub msaa: u32,
    pub ibl_mc: u32,
    pub ibl_face: u32,
    pub ibl_samples: u32,
    pub ibl_mips: u32,
    pub ibl_diffuse: String,
    pub ibl_multiscatter: bool,
}

/// An environment override: each field given replaces the scene's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvSpec {
    /// The map as written in the job file (a path relative to it, or a bundled map's name).
    pub map: Option<String>,
    pub map_sha256: Option<String>,
    pub color: Option<[f32; 3]>,
    pub intensity: Option<f32>,
    pub rotation_y: Option<f32>,
    pub background: Option<bool>,
    pub lighting: Option<bool>,
}

/// Everything but the scene and camera that decides a frame's file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    /// `None`: the scene's.
    pub width: Option<u32>,
    pub height: Option<u32>,
    /// `png` (8-bit sRGB, tone mapped) or `exr` (linear radiance, f32).
    pub format: String,
    pub exposure: Option<f32>,
    pub tonemap: Option<String>,
    pub quality: Quality,
    pub environment: Option<EnvSpec>,
}

/// A frame as the manifest describes it: identity, output file, and what decides its bytes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameSpec {
    pub job: String,
    pub frame: u32,
    /// Relative to the output folder: `<job>/<frame:05>.<ext>`.
    pub file: String,
    /// As the job file names it: a built-in name or a path relative to the job file.
    pub scene: String,
    /// SHA-256 of the scene file's bytes (a built-in's TOML for a built-in).
    pub scene_sha256: String,
    pub camera: CameraSpec,
    pub settings: Settings,
}

/// One frame of the batch.
#[derive(Clone, Debug)]
pub struct Frame {
    pub spec: FrameSpec,
    /// SHA-256 of the crate version and the spec: equal hashes, equal files.
    pub spec_sha256: String,
    /// What `scene::load` is given (a built-in name or a path usable from here).
    pub scene_ref: String,
    /// The override's map, resolved.
    pub env_map: Option<PathBuf>,
}

impl Frame {
    pub fn tonemap(&self) -> Option<Tonemap> {
        self.spec
            .settings
            .tonemap
            .as_deref()
            .and_then(Tonemap::parse)
    }
}

/// A job: its name, its place in the frame list, whether it moves the camera.
#[derive(Clone, Debug)]
pub struct JobInfo {
    pub name: String,
    /// Index of its first frame in [`Batch::frames`].
    pub first: usize,
    pub count: usize,
    /// An orbit or a path (gets an animated preview).
    pub animated: bool,
}

/// A parsed job file.
#[derive(Clone, Debug)]
pub struct Batch {
    pub path: PathBuf,
    pub sha256: String,
    pub jobs: Vec<JobInfo>,
    pub frames: Vec<Frame>,
}

/// Read, check and expand a job file.
pub fn load(path: &Path) -> Result<Batch> {
    if path.is_dir() {
        return Err(Error::file(path, "is a directory, expected a job file"));
    }
    let bytes = std::fs::read(path).map_err(|e| {
        let msg = match e.kind() {
            std::io::ErrorKind::NotFound => "file not found".to_string(),
            _ => format!("cannot read: {e}"),
        };
        Error::file(path, msg)
    })?;
    let text = String::from_utf8(bytes).map_err(|_| Error::file(path, "not valid UTF-8 text"))?;
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    parse(&text, path, &base)
}

/// Parse job text; `path` names the file in errors, `base` is where relative paths start.
pub fn parse(text: &str, path: &Path, base: &Path) -> Result<Batch> {
    let file: FileJobs = scene::file::from_toml(text, path)?;
    if file.jobs.is_empty() {
        return Err(Error::file(
            path,
            "no [[job]] tables: a job file lists at least one job",
        ));
    }
    let mut cx = Expand {
        path,
        base,
        frames: Vec::new(),
        jobs: Vec::new(),
        names: BTreeSet::new(),
    };
    for job in &file.jobs {
        cx.job(&file.defaults, job)?;
    }
    Ok(Batch {
        path: path.to_path_buf(),
        sha256: sha256_hex(text.as_bytes()),
        jobs: cx.jobs,
        frames: cx.frames,
    })
}

struct Expand<'a> {
    path: &'a Path,
    base: &'a Path,
    frames: Vec<Frame>,
    jobs: Vec<JobInfo>,
    names: BTreeSet<String>,
}

/// A scene of a job: as written (relative), what to load, its file's hash.
struct SceneEntry {
    shown: String,
    load: String,
    sha256: String,
}

/// The camera moves of a job, one per frame.
enum Moves {
    Still,
    Orbit {
        around: Around,
        frames: u32,
        degrees: f64,
        start: f64,
    },
    Path(Vec<PathPoint>),
}

impl Moves {
    fn count(&self) -> u32 {
        match self {
            Moves::Still => 1,
            Moves::Orbit { frames, .. } => *frames,
            Moves::Path(p) => p.len() as u32,
        }
    }
    fn spec(&self, k: u32) -> CameraSpec {
        match self {
            Moves::Still => CameraSpec::Scene,
            Moves::Orbit {
                around,
                frames,
                degrees,
                start,
            } => CameraSpec::Orbit {
                around: *around,
                degrees: camera::orbit_angle(*start, *degrees, k, *frames),
            },
            Moves::Path(p) => {
                let p = &p[k as usize];
                CameraSpec::Path {
                    eye: p.eye.to_array(),
                    target: p.target.to_array(),
                    up: p.up.to_array(),
                    fov: p.fov,
                }
            }
        }
    }
}

fn msaa_one() -> u32 {
    1
}
fn is_msaa_one(n: &u32) -> bool {
    *n == 1
}

fn pick<T: Clone>(job: &Option<T>, default: &Option<T>) -> Option<T> {
    job.clone().or_else(|| default.clone())
}

impl Expand<'_> {
    fn err(&self, job: &str, msg: impl std::fmt::Display) -> Error {
        Error::file(self.path, format!("job '{job}': {msg}"))
    }

    fn job(&mut self, defaults: &FileSettings, job: &FileJob) -> Result<()> {
        let name = job.name.as_str();
        self.check_name(name)?;
        let scenes = self.scenes(job)?;
        let settings = self.settings(name, defaults, job)?;
        let moves = self.moves(name, job)?;
        let per_scene = moves.count();
        let total = scenes.len() as u64 * per_scene as u64;
        if self.frames.len() as u64 + total > MAX_FRAMES as u64 {
            return Err(self.err(
                name,
                format!("the batch would have more than {MAX_FRAMES} frames"),
            ));
        }
        let first = self.frames.len();
        let ext = settings.format.clone();
        for (si, sc) in scenes.iter().enumerate() {
            for k in 0..per_scene {
                let frame = si as u32 * per_scene + k;
                let spec = FrameSpec {
                    job: name.to_string(),
                    frame,
                    file: format!("{name}/{frame:05}.{ext}"),
                    scene: sc.shown.clone(),
                    scene_sha256: sc.sha256.clone(),
                    camera: moves.spec(k),
                    settings: settings.clone(),
                };
                let spec_sha256 = spec_hash(&spec);
                self.frames.push(Frame {
                    spec,
                    spec_sha256,
                    scene_ref: sc.load.clone(),
                    env_map: settings
                        .environment
                        .as_ref()
                        .and_then(|e| e.map.as_ref())
                        .map(|m| resolve_env_map(self.base, m)),
                });
            }
        }
        self.jobs.push(JobInfo {
            name: name.to_string(),
            first,
            count: self.frames.len() - first,
            animated: !matches!(moves, Moves::Still),
        });
        Ok(())
    }

    fn check_name(&mut self, name: &str) -> Result<()> {
        let ok = !name.is_empty()
            && !name.starts_with('.')
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
        if !ok {
            return Err(Error::file(
                self.path,
                format!(
                    "job name '{name}' must be letters, digits, '-', '_' or '.' (not first): it names the output folder"
                ),
            ));
        }
        if RESERVED_NAMES.contains(&name) {
            return Err(self.err(
                name,
                format!(
                    "the name is reserved for the batch's own files ({})",
                    RESERVED_NAMES.join(", ")
                ),
            ));
        }
        if !self.names.insert(name.to_string()) {
            return Err(self.err(
                name,
                "two jobs have this name (each job writes its own folder)",
            ));
        }
        Ok(())
    }

    fn scenes(&self, job: &FileJob) -> Result<Vec<SceneEntry>> {
        let name = job.name.as_str();
        let list: Vec<String> = match (&job.scene, &job.scenes) {
            (Some(s), None) => vec![s.clone()],
            (None, Some(l)) if l.is_empty() => {
                return Err(self.err(name, "`scenes` is an empty list"));
            }
            (None, Some(l)) => l.clone(),
            (Some(_), Some(_)) => {
                return Err(self.err(name, "give either `scene` or `scenes`, not both"));
            }
            (None, None) => {
                return Err(self.err(
                    name,
                    "no scene: give `scene = \"NAME|FILE\"` or `scenes = [...]` (names, files, globs)",
                ));
            }
        };
        let mut out = Vec::new();
        for entry in &list {
            if let Some(b) = builtin::find(entry) {
                let bytes = crate::assets::read(&b.path())?;
                out.push(SceneEntry {
                    shown: entry.clone(),
                    load: entry.clone(),
                    sha256: sha256_hex(&bytes),
                });
            } else if entry.contains(['*', '?', '[']) {
                let matches = self.glob(name, entry)?;
                if matches.is_empty() {
                    return Err(self.err(
                        name,
                        format!(
                            "scenes pattern '{entry}' matches no file (relative to {})",
                            shown_dir(self.base)
                        ),
                    ));
                }
                for p in matches {
                    out.push(self.scene_file(name, &p)?);
                }
            } else {
                let p = self.base.join(entry);
                // A missing file (not one of the embedded assets either): say what was looked for.
                if !p.exists() && crate::assets::read(&p).is_err() {
                    let hint = if Path::new(entry).extension().is_none() {
                        format!(
                            " and not a built-in scene (built-ins: {})",
                            builtin::NAMES.join(", ")
                        )
                    } else {
                        String::new()
                    };
                    return Err(self.err(
                        name,
                        format!("scene '{entry}': file {} not found{hint}", p.display()),
                    ));
                }
                out.push(self.scene_file(name, &p)?);
            }
        }
        Ok(out)
    }

    /// Files matching `pattern` (relative to the job file), sorted.
    fn glob(&self, job: &str, pattern: &str) -> Result<Vec<PathBuf>> {
        // The job file's folder is literal (escaped), only the pattern is a pattern.
        let base = self.base.to_string_lossy();
        let full = if base.is_empty() || Path::new(pattern).is_absolute() {
            pattern.to_string()
        } else {
            format!("{}/{pattern}", glob::Pattern::escape(&base))
        };
        let paths = glob::glob(&full)
            .map_err(|e| self.err(job, format!("scenes pattern '{pattern}': {e}")))?;
        let mut out: Vec<PathBuf> = paths
            .filter_map(|p| p.ok())
            .filter(|p| p.is_file())
            .collect();
        out.sort();
        Ok(out)
    }

    fn scene_file(&self, job: &str, p: &Path) -> Result<SceneEntry> {
        let bytes = crate::assets::read(p).map_err(|e| self.err(job, format!("scene: {e}")))?;
        let shown = p.strip_prefix(self.base).unwrap_or(p);
        Ok(SceneEntry {
            shown: shown.to_string_lossy().replace('\\', "/"),
            load: p.to_string_lossy().into_owned(),
            sha256: sha256_hex(&bytes),
        })
    }

    fn settings(&self, name: &str, d: &FileSettings, j: &FileJob) -> Result<Settings> {
        let dim = |what: &str, v: Option<u32>| -> Result<Option<u32>> {
            match v {
                Some(v) if v == 0 || v > scene::MAX_DIM => Err(self.err(
                    name,
                    format!("{what} = {v} must be in 1..={}", scene::MAX_DIM),
                )),
                _ => Ok(v),
            }
        };
        let width = dim("width", pick(&j.width, &d.width))?;
        let height = dim("height", pick(&j.height, &d.height))?;
        if let (Some(w), Some(h)) = (width, height) {
            scene::validate_size(w, h).map_err(|e| self.err(name, e))?;
        }
        let format = pick(&j.format, &d.format).unwrap_or_else(|| "png".into());
        if format != "png" && format != "exr" {
            return Err(self.err(
                name,
                format!("format = \"{format}\": use \"png\" or \"exr\""),
            ));
        }
        let exposure = pick(&j.exposure, &d.exposure);
        if exposure.is_some_and(|e| !e.is_finite()) {
            return Err(self.err(name, "exposure must be finite"));
        }
        let tonemap = pick(&j.tonemap, &d.tonemap);
        if let Some(t) = &tonemap
            && Tonemap::parse(t).is_none()
        {
            return Err(self.err(
                name,
                format!("tonemap = \"{t}\": use one of {}", Tonemap::NAMES),
            ));
        }
        let quality = self.quality(name, &d.quality, &j.quality)?;
        let environment = self.environment(name, &d.environment, &j.environment)?;
        Ok(Settings {
            width,
            height,
            format,
            exposure,
            tonemap,
            quality,
            environment,
        })
    }

    fn quality(
        &self,
        name: &str,
        d: &Option<FileQuality>,
        j: &Option<FileQuality>,
    ) -> Result<Quality> {
        let (d, j) = (d.clone().unwrap_or_default(), j.clone().unwrap_or_default());
        let base = crate::env::IblSettings::default();
        let q = Quality {
            ssaa: pick(&j.ssaa, &d.ssaa).unwrap_or(1),
            msaa: pick(&j.msaa, &d.msaa).unwrap_or(1),
            ibl_mc: pick(&j.ibl_mc, &d.ibl_mc).unwrap_or(0),
            ibl_face: pick(&j.ibl_face, &d.ibl_face).unwrap_or(base.face_size),
            ibl_samples: pick(&j.ibl_samples, &d.ibl_samples).unwrap_or(base.prefilter_samples),
            ibl_mips: pick(&j.ibl_mips, &d.ibl_mips).unwrap_or(base.specular_mips),
            ibl_diffuse: pick(&j.ibl_diffuse, &d.ibl_diffuse).unwrap_or_else(|| {
                match base.diffuse {
                    crate::env::DiffuseMode::Sh9 => "sh9".into(),
                    crate::env::DiffuseMode::Cubemap => "cubemap".into(),
                }
            }),
            ibl_multiscatter: pick(&j.ibl_multiscatter, &d.ibl_multiscatter)
                .unwrap_or(base.multiscatter),
        };
        if !(1..=4).contains(&q.ssaa) {
            return Err(self.err(
                name,
                format!("quality.ssaa = {} must be 1, 2, 3 or 4", q.ssaa),
            ));
        }
        if let Err(m) = crate::raster::msaa::check(q.msaa) {
            return Err(self.err(name, format!("quality.{m}")));
        }
        if q.ibl_mc > 65536 {
            return Err(self.err(
                name,
                format!("quality.ibl_mc = {} must be at most 65536", q.ibl_mc),
            ));
        }
        if q.ibl_diffuse != "sh9" && q.ibl_diffuse != "cubemap" {
            return Err(self.err(
                name,
                format!(
                    "quality.ibl_diffuse = \"{}\": use \"sh9\" or \"cubemap\"",
                    q.ibl_diffuse
                ),
            ));
        }
        ibl_settings(&q)
            .validate()
            .map_err(|e| self.err(name, format!("quality: {e}")))?;
        Ok(q)
    }

    fn environment(
        &self,
        name: &str,
        d: &Option<FileEnv>,
        j: &Option<FileEnv>,
    ) -> Result<Option<EnvSpec>> {
        if d.is_none() && j.is_none() {
            return Ok(None);
        }
        let (d, j) = (d.clone().unwrap_or_default(), j.clone().unwrap_or_default());
        // A job's `map` replaces a default `color` and the other way round.
        let (map, color) = if j.map.is_some() || j.color.is_some() {
            (j.map.clone(), j.color)
        } else {
            (d.map.clone(), d.color)
        };
        if map.is_some() && color.is_some() {
            return Err(self.err(name, "environment: give either `map` or `color`, not both"));
        }
        let e = EnvSpec {
            map_sha256: None,
            map,
            color,
            intensity: pick(&j.intensity, &d.intensity),
            rotation_y: pick(&j.rotation_y, &d.rotation_y),
            background: pick(&j.background, &d.background),
            lighting: pick(&j.lighting, &d.lighting),
        };
        if let Some(c) = e.color
            && c.iter().any(|v| !v.is_finite() || *v < 0.0)
        {
            return Err(self.err(name, "environment.color must be finite and not negative"));
        }
        if e.intensity.is_some_and(|v| !v.is_finite() || v < 0.0) {
            return Err(self.err(
                name,
                "environment.intensity must be finite and not negative",
            ));
        }
        if e.rotation_y.is_some_and(|v| !v.is_finite()) {
            return Err(self.err(name, "environment.rotation_y must be finite"));
        }
        let map_sha256 = match &e.map {
            None => None,
            Some(m) => {
                let p = resolve_env_map(self.base, m);
                let bytes = crate::assets::read(&p)
                    .map_err(|err| self.err(name, format!("environment.map '{m}': {err}")))?;
                Some(sha256_hex(&bytes))
            }
        };
        Ok(Some(EnvSpec { map_sha256, ..e }))
    }

    fn moves(&self, name: &str, job: &FileJob) -> Result<Moves> {
        match (&job.orbit, &job.path) {
            (None, None) => Ok(Moves::Still),
            (Some(_), Some(_)) => Err(self.err(name, "give either `orbit` or `path`, not both")),
            (Some(o), None) => {
                if o.frames == 0 {
                    return Err(self.err(name, "orbit.frames = 0: a job needs at least 1 frame"));
                }
                if o.frames as usize > MAX_FRAMES {
                    return Err(self.err(
                        name,
                        format!("orbit.frames = {} is more than {MAX_FRAMES}", o.frames),
                    ));
                }
                if !o.degrees.is_finite() || !o.start.is_finite() {
                    return Err(self.err(name, "orbit.degrees and orbit.start must be finite"));
                }
                let around = match o.around.as_deref() {
                    None | Some("camera") => Around::Camera,
                    Some("model") => Around::Model,
                    Some(other) => {
                        return Err(self.err(
                            name,
                            format!("orbit.around = \"{other}\": use \"camera\" or \"model\""),
                        ));
                    }
                };
                Ok(Moves::Orbit {
                    around,
                    frames: o.frames,
                    degrees: o.degrees,
                    start: o.start,
                })
            }
            (None, Some(p)) => self.path(name, p),
        }
    }

    fn path(&self, name: &str, p: &FilePath) -> Result<Moves> {
        let interp = match p.interpolate.as_deref() {
            None | Some("smooth") => Interpolation::Smooth,
            Some("linear") => Interpolation::Linear,
            Some(other) => {
                return Err(self.err(
                    name,
                    format!("path.interpolate = \"{other}\": use \"smooth\" or \"linear\""),
                ));
            }
        };
        if p.keys.is_empty() {
            return Err(self.err(
                name,
                "path has no keys: add [[job.path.key]] tables (frame, eye, target, fov)",
            ));
        }
        let with_fov = p.keys.iter().filter(|k| k.fov.is_some()).count();
        if with_fov != 0 && with_fov != p.keys.len() {
            return Err(self.err(
                name,
                "path: give `fov` in every key or in none (none: the scene camera's)",
            ));
        }
        let mut keys = Vec::with_capacity(p.keys.len());
        for (i, k) in p.keys.iter().enumerate() {
            if i > 0 && k.frame <= p.keys[i - 1].frame {
                return Err(self.err(
                    name,
                    format!(
                        "path key {} has frame {}, not after the previous key's {}",
                        i + 1,
                        k.frame,
                        p.keys[i - 1].frame
                    ),
                ));
            }
            let vals = k.eye.iter().chain(&k.target).chain(k.up.iter().flatten());
            if vals.chain(&k.fov).any(|v| !v.is_finite()) {
                return Err(self.err(name, format!("path key {}: values must be finite", i + 1)));
            }
            keys.push(Key {
                frame: k.frame,
                eye: Vec3::from_array(k.eye),
                target: Vec3::from_array(k.target),
                fov: k.fov,
                up: k.up.map(Vec3::from_array).unwrap_or(Vec3::Y),
            });
        }
        let last = keys[keys.len() - 1].frame;
        let frames = p.frames.unwrap_or(last.saturating_add(1));
        if frames == 0 {
            return Err(self.err(name, "path.frames = 0: a job needs at least 1 frame"));
        }
        if frames as usize > MAX_FRAMES {
            return Err(self.err(
                name,
                format!("path.frames = {frames} is more than {MAX_FRAMES}"),
            ));
        }
        if last >= frames {
            return Err(self.err(
                name,
                format!("path key at frame {last} is beyond the path's {frames} frames"),
            ));
        }
        let mut points = Vec::with_capacity(frames as usize);
        for f in 0..frames {
            let pt = camera::path_point(&keys, interp, f);
            let probe = pt.camera(&scene::Camera {
                eye: pt.eye,
                target: pt.target,
                up: pt.up,
                fov_y: 45.0,
                near: 0.05,
            });
            probe
                .validate()
                .map_err(|e| self.err(name, format!("path frame {f}: {e}")))?;
            points.push(pt);
        }
        Ok(Moves::Path(points))
    }
}

/// The file of an environment map named in a job file: a path relative to it, or the name
/// of a map bundled with specula (`studio`, `esplanade`, ... — `assets/env/NAME.exr`).
pub fn resolve_env_map(base: &Path, m: &str) -> PathBuf {
    let p = base.join(m);
    let bundled = crate::assets::root().join("env").join(format!("{m}.exr"));
    let is_name = !m.contains(['/', '\\', '.']);
    if is_name && !p.exists() && crate::assets::read(&bundled).is_ok() {
        bundled
    } else {
        p
    }
}

/// The folder relative paths start from, for messages.
fn shown_dir(base: &Path) -> String {
    if base.as_os_str().is_empty() {
        ".".into()
    } else {
        base.display().to_string()
    }
}

/// The hash that says "this file is that frame": the crate version and the spec.
pub fn spec_hash(spec: &FrameSpec) -> String {
    let json = serde_json::to_string(spec).expect("a frame spec serialises");
    sha256_hex(
        format!(
            "specula-batch-frame/1\n{}\n{json}",
            env!("CARGO_PKG_VERSION")
        )
        .as_bytes(),
    )
}

/// The image-light settings of a frame's quality.
pub fn ibl_settings(q: &Quality) -> crate::env::IblSettings {
    crate::env::IblSettings {
        face_size: q.ibl_face,
        prefilter_samples: q.ibl_samples,
        specular_mips: q.ibl_mips,
        diffuse: if q.ibl_diffuse == "sh9" {
            crate::env::DiffuseMode::Sh9
        } else {
            crate::env::DiffuseMode::Cubemap
        },
        multiscatter: q.ibl_multiscatter,
        ..crate::env::IblSettings::default()
    }
}
