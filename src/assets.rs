//! File access with a built-in fallback: the built-in scenes, their meshes and environment
//! maps are compiled into the binary, so `specula render spheres` works from any directory
//! and from a copied binary. Reads go to the disk first; a path under the crate's own
//! `assets/` folder that is not on disk is served from the embedded copy.

use crate::error::{Error, Result};
use std::borrow::Cow;
use std::path::{Component, Path, PathBuf};

/// The crate's `assets/` folder as it was at build time.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets")
}

macro_rules! embed {
    ($($p:literal),* $(,)?) => {
        &[$(($p, include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/", $p)) as &[u8])),*]
    };
}

/// Files under `assets/` that are compiled in.
static EMBEDDED: &[(&str, &[u8])] = embed![
    "scenes/example.toml",
    "scenes/spheres.toml",
    "scenes/suzanne.toml",
    "scenes/bunny.toml",
    "scenes/furnace.toml",
    "scenes/lights.toml",
    "scenes/many_lights.toml",
    "scenes/stress.toml",
    "scenes/textured.toml",
    "scenes/shadows.toml",
    "textures/checker_base.png",
    "textures/checker_mr.png",
    "textures/bricks_base.png",
    "textures/bricks_normal.png",
    "textures/bricks_ao.png",
    "textures/bricks_mr.png",
    "textures/bricks_emissive.png",
    "models/suzi.obj",
    "models/bunny.obj",
    "env/studio.exr",
    "env/esplanade.exr",
    "env/park.exr",
    "env/sunset.exr",
];

/// Lexically normalise `a/b/../c` to `a/c` (no file-system access).
pub fn normalize(p: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            Component::ParentDir => {
                if !out.pop() {
                    out.push("..");
                }
            }
            Component::CurDir => {}
            other => out.push(other.as_os_str()),
        }
    }
    out
}

fn embedded(path: &Path) -> Option<&'static [u8]> {
    let rel = normalize(path);
    let rel = rel.strip_prefix(normalize(&root())).ok()?;
    let key = rel.to_str()?.replace('\\', "/");
    EMBEDDED.iter().find(|(k, _)| *k == key).map(|(_, v)| *v)
}

/// Read a whole file, with the embedded fallback. Errors name the file.
pub fn read(path: &Path) -> Result<Cow<'static, [u8]>> {
    match std::fs::read(path) {
        Ok(bytes) => Ok(Cow::Owned(bytes)),
        Err(e) => {
            if let Some(b) = embedded(path) {
                return Ok(Cow::Borrowed(b));
            }
            if path.is_dir() {
                return Err(Error::file(path, "is a directory, expected a file"));
            }
            let msg = match e.kind() {
                std::io::ErrorKind::NotFound => "file not found".to_string(),
                _ => format!("cannot read: {e}"),
            };
            Err(Error::file(path, msg))
        }
    }
}

/// Read a UTF-8 text file, with the embedded fallback.
pub fn read_text(path: &Path) -> Result<String> {
    let bytes = read(path)?;
    String::from_utf8(bytes.into_owned()).map_err(|_| Error::file(path, "not valid UTF-8 text"))
}
