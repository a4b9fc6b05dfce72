//! Output: PNG (8-bit sRGB) and OpenEXR (linear f32 RGB), chosen by the file extension.
//!
//! Every write goes to a temporary file in the target directory and is renamed into place,
//! so an existing output is never half-overwritten, and nothing is left at the output path
//! when an error occurs.

use crate::error::{Error, Result};
use glam::Vec3;
use std::path::{Path, PathBuf};

/// Output formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Png,
    Exr,
}

impl Format {
    pub fn from_path(path: &Path) -> Result<Self> {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            .as_deref()
        {
            Some("png") => Ok(Self::Png),
            Some("exr") => Ok(Self::Exr),
            _ => Err(Error::file(
                path,
                "unsupported output extension (use .png or .exr)",
            )),
        }
    }
}

fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

/// Write via a temporary file + rename; `write` writes to the temporary path.
fn atomic(path: &Path, write: impl FnOnce(&Path) -> std::result::Result<(), String>) -> Result<()> {
    if path.is_dir() {
        return Err(Error::file(path, "is a directory"));
    }
    if let Some(dir) = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty() && !d.is_dir())
    {
        let msg = format!("directory {} does not exist", dir.display());
        return Err(Error::file(path, msg));
    }
    let tmp = temp_path(path);
    if let Err(e) = write(&tmp) {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::file(path, format!("cannot write: {e}")));
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::file(path, format!("cannot write: {e}"))
    })
}

/// Write row-major RGB8 as PNG.
pub fn write_png(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<()> {
    atomic(path, |tmp| {
        image::save_buffer_with_format(
            tmp,
            rgb,
            width,
            height,
            image::ColorType::Rgb8,
            image::ImageFormat::Png,
        )
        .map_err(|e| e.to_string())
    })
}

/// Write row-major linear RGB as a 32-bit float EXR.
pub fn write_exr(path: &Path, width: u32, height: u32, rgb: &[Vec3]) -> Result<()> {
    use exr::prelude::*;
    atomic(path, |tmp| {
        let w = width as usize;
        let channels = SpecificChannels::rgb(|p: Vec2<usize>| {
            let c = rgb[p.y() * w + p.x()];
            (c.x, c.y, c.z)
        });
        let image = Image::from_channels((width as usize, height as usize), channels);
        image.write().to_file(tmp).map_err(|e| e.to_string())
    })
}
