//! The library API: load a scene, prepare it once, render frames, read their linear pixels
//! or write them as files, compare two images.
//!
//! Takes: a built-in scene name or a scene/model file ([`load`]), or a [`Scene`] built by
//! hand. Produces: [`Image`]s of linear radiance that write to PNG and EXR byte for byte as
//! `specula render` writes them, and [`Metrics`] between two images ([`compare()`]).
//!
//! Every function here strings the stage modules together exactly as the CLI does (the
//! same preparation path, [`crate::render::render`] on the global rayon pool, the same
//! resolve), so an image rendered here is the CLI's image; every failure is the crate's
//! one-line [`Error`], never a panic.

use crate::compare::Metrics;
use crate::env::{Ibl, IblSettings, prepare_scene_light};
use crate::error::{Error, Result};
use crate::frame::Frame;
use crate::output::{self, Format};
use crate::raster::bin::Grid;
use crate::raster::tile::{TILE, TILE_PIXELS};
use crate::render::{RenderOptions, Stats};
use crate::scene::{self, Scene, Tonemap};
use crate::shade::ImageLight;
use glam::Vec3;
use rayon::prelude::*;
use std::path::Path;

/// Load a scene: a built-in name (`"spheres"`, `"suzanne"`, `"bunny"`, `"lights"`, … — the
/// list `specula scenes` prints), a glTF 2.0 model (`.gltf`, `.glb`), an OBJ model (`.obj`,
/// with its MTL materials) or a TOML scene file (any other extension).
///
/// A model file loaded on its own gets its own camera (glTF) or one that frames it, the
/// built-in `studio` environment, and 640×360 at exposure 0 with ACES. Change
/// `scene.image` (size, exposure, tone map) or anything else before [`Prepared::new`].
///
/// # Errors
/// A missing or malformed file, an unknown built-in name, a path that is not UTF-8.
pub fn load(name_or_path: impl AsRef<Path>) -> Result<Scene> {
    let path = name_or_path.as_ref();
    let name = path
        .to_str()
        .ok_or_else(|| Error::file(path, "path is not valid UTF-8"))?;
    scene::load(name)
}

/// A scene ready to render: the scene, its prepared image light (built once — cubemap,
/// prefiltered levels, irradiance, DFG table — or read from the disk cache, as
/// `specula render` does) and the warnings of loading and preparing. Renders any number of
/// frames, each on all cores (the global rayon pool).
pub struct Prepared {
    scene: Scene,
    light: Option<Ibl>,
    warnings: Vec<String>,
}

impl std::fmt::Debug for Prepared {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Prepared")
            .field("scene", &self.scene.name)
            .field("image_light", &self.light.is_some())
            .field("warnings", &self.warnings)
            .finish()
    }
}

impl Prepared {
    /// Prepare `scene` with the default image-light settings (those of `specula render`).
    ///
    /// # Errors
    /// See [`Prepared::with_settings`].
    pub fn new(scene: Scene) -> Result<Prepared> {
        Self::with_settings(scene, &IblSettings::default())
    }

    /// Prepare `scene` with the given image-light settings (the CLI's `--ibl-*` flags). A
    /// scene whose environment gives neither light nor background skips preparing. The DFG
    /// table is built for the scene's geometry term (`scene.geometry`, which replaces
    /// `settings.geometry`), so every frame uses one BRDF.
    ///
    /// # Errors
    /// A zero or absurd image size or a non-finite exposure in `scene.image`, a camera that
    /// cannot form a view, settings out of range, an environment map that cannot be read,
    /// or (for scenes built by hand) a mesh whose indices, attributes or material do not
    /// match its vertices.
    pub fn with_settings(mut scene: Scene, settings: &IblSettings) -> Result<Prepared> {
        settings.validate()?;
        check_scene(&mut scene)?;
        let mut warnings = scene.warnings.clone();
        let settings = IblSettings {
            geometry: scene.geometry,
            direction: scene.ibl_direction,
            ..settings.clone()
        };
        let light = prepare_scene_light(&scene.environment, &settings)?.map(|(ibl, report)| {
            warnings.extend(report.warnings);
            ibl
        });
        Ok(Prepared {
            scene,
            light,
            warnings,
        })
    }

    /// The scene being rendered.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// What was repaired while loading (dropped triangles, cleaned texels) and what went
    /// wrong but did not stop preparing (an unwritable cache): one line each.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Render a frame at the scene's image size (`scene.image.width × height`).
    ///
    /// # Errors
    /// See [`Prepared::render_size`].
    pub fn render(&self, options: &RenderOptions) -> Result<Image> {
        let image = &self.scene.image;
        self.render_size(image.width, image.height, options)
    }

    /// Render a frame at `width × height` (the camera's vertical field of view is kept).
    ///
    /// The image remembers how it is displayed: with the scene's exposure and tone map, or,
    /// for a false-colour debug view ([`DebugView::is_false_colour`]), at exposure 0 with no
    /// tone curve — as `specula render` writes it.
    ///
    /// # Errors
    /// A zero or absurd size, `options.ssaa` outside 1..=4, `options.msaa` not 1, 4 or 8.
    ///
    /// [`DebugView::is_false_colour`]: crate::DebugView::is_false_colour
    pub fn render_size(&self, width: u32, height: u32, options: &RenderOptions) -> Result<Image> {
        scene::validate_size(width, height).map_err(Error::invalid)?;
        if !(1..=4).contains(&options.ssaa) {
            return Err(Error::invalid(format!(
                "ssaa = {} must be 1, 2, 3 or 4",
                options.ssaa
            )));
        }
        crate::raster::msaa::check(options.msaa).map_err(Error::invalid)?;
        crate::render::check_blend(&self.scene, options.msaa).map_err(Error::invalid)?;
        let light = self.light.as_ref().map(|l| l as &dyn ImageLight);
        let (frame, stats) = crate::render::render(&self.scene, width, height, light, *options);
        let (exposure, tonemap) = if options.debug.is_false_colour() {
            (0.0, Tonemap::None)
        } else {
            (self.scene.image.exposure, self.scene.image.tonemap)
        };
        Ok(Image {
            width,
            height,
            linear: frame.linear(),
            stats: Some(stats),
            exposure,
            tonemap,
        })
    }
}

/// What the renderers need of a scene that [`load`] guarantees and a hand-built one may
/// not: textured meshes completed as the loaders complete them (uvs, tangents), then every
/// size, index and reference checked.
fn check_scene(scene: &mut Scene) -> Result<()> {
    let name = scene.name.clone();
    let bad = |msg: String| Error::invalid(format!("scene '{name}': {msg}"));
    scene.image.validate().map_err(bad)?;
    scene.camera.validate().map_err(bad)?;
    let textures = scene.textures.textures.len();
    for m in &scene.materials {
        let t = m.textures;
        let slots = [
            t.base_color,
            t.metallic_roughness,
            t.normal,
            t.occlusion,
            t.emissive,
        ];
        if let Some(i) = slots
            .into_iter()
            .flatten()
            .find(|&i| i as usize >= textures)
        {
            return Err(bad(format!(
                "material '{}' reads texture {i} of {textures}",
                m.name
            )));
        }
    }
    let mesh_err = |mesh: &scene::Mesh, what: String| bad(format!("mesh '{}': {what}", mesh.name));
    for mesh in &scene.meshes {
        let n = mesh.positions.len();
        if mesh.material as usize >= scene.materials.len() {
            let what = format!("material {} of {}", mesh.material, scene.materials.len());
            return Err(mesh_err(mesh, what));
        }
        if mesh.indices.iter().flatten().any(|&i| i as usize >= n) {
            return Err(mesh_err(
                mesh,
                format!("a triangle index is not below {n} (its vertex count)"),
            ));
        }
        if !mesh.positions.iter().all(|p| p.is_finite()) {
            return Err(mesh_err(mesh, "a vertex position is not finite".into()));
        }
    }
    // A no-op on loaded scenes: the loaders did it last.
    scene::complete_textured_meshes(scene);
    for mesh in &scene.meshes {
        let n = mesh.positions.len();
        if mesh.normals.len() != n {
            let what = format!("{} normals for {n} vertices", mesh.normals.len());
            return Err(mesh_err(mesh, what));
        }
        let attrs = [
            ("uvs", mesh.uvs.len()),
            ("colours", mesh.colors.len()),
            ("tangents", mesh.tangents.len()),
        ];
        if let Some((what, len)) = attrs.into_iter().find(|&(_, len)| len != 0 && len != n) {
            return Err(mesh_err(mesh, format!("{len} {what} for {n} vertices")));
        }
    }
    Ok(())
}

/// A rendered (or read) image: `width × height` linear RGB radiance, row-major, top row
/// first, plus how it is displayed — the exposure and tone map a PNG of it gets.
#[derive(Clone)]
pub struct Image {
    width: u32,
    height: u32,
    linear: Vec<Vec3>,
    stats: Option<Stats>,
    exposure: f32,
    tonemap: Tonemap,
}

impl std::fmt::Debug for Image {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Image")
            .field("width", &self.width)
            .field("height", &self.height)
            .field("exposure", &self.exposure)
            .field("tonemap", &self.tonemap)
            .field("rendered", &self.stats.is_some())
            .finish_non_exhaustive()
    }
}

impl Image {
    /// An image from row-major linear RGB (top row first), displayed at exposure 0 with
    /// ACES (the scene-file defaults).
    ///
    /// ```
    /// use specula::{Image, Tonemap, Vec3};
    /// let grey = Image::from_linear(2, 1, vec![Vec3::splat(0.18), Vec3::ONE])?;
    /// assert_eq!(grey.pixel(1, 0), Vec3::ONE);
    /// // The bytes a PNG of it holds, here without a tone curve: sRGB(0.18) = 118.
    /// let rgb = grey.with_tone_mapping(0.0, Tonemap::None)?.to_srgb8();
    /// assert_eq!(rgb, [118, 118, 118, 255, 255, 255]);
    /// # Ok::<(), specula::Error>(())
    /// ```
    ///
    /// # Errors
    /// A zero or absurd size, or a pixel count other than `width × height`.
    pub fn from_linear(width: u32, height: u32, linear: Vec<Vec3>) -> Result<Image> {
        scene::validate_size(width, height).map_err(Error::invalid)?;
        if linear.len() != width as usize * height as usize {
            return Err(Error::invalid(format!(
                "{} pixels do not make a {width}x{height} image",
                linear.len()
            )));
        }
        Ok(Image {
            width,
            height,
            linear,
            stats: None,
            exposure: 0.0,
            tonemap: Tonemap::Aces,
        })
    }

    /// Read an image file: EXR or Radiance `.hdr` (linear, displayed at exposure 0 with
    /// ACES) or PNG (decoded from sRGB to linear, displayed at exposure 0 with no tone
    /// curve, so that writing it back gives the same 8-bit values).
    ///
    /// # Errors
    /// A missing or unreadable file, an extension other than `.exr`, `.hdr` or `.png`.
    pub fn read(path: impl AsRef<Path>) -> Result<Image> {
        let path = path.as_ref();
        let (w, h, px, was_linear) = output::read_image(path)?;
        let img = Image::from_linear(w, h, px).map_err(|e| Error::file(path, e))?;
        let tonemap = if was_linear {
            Tonemap::Aces
        } else {
            Tonemap::None
        };
        Ok(Image { tonemap, ..img })
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Linear RGB radiance, row-major, top row first (`width × height` values).
    pub fn linear(&self) -> &[Vec3] {
        &self.linear
    }

    /// The pixels, without copying.
    pub fn into_linear(self) -> Vec<Vec3> {
        self.linear
    }

    /// Linear radiance of pixel (x, y), y = 0 at the top.
    ///
    /// # Panics
    /// When (x, y) is outside the image.
    pub fn pixel(&self, x: u32, y: u32) -> Vec3 {
        assert!(
            x < self.width && y < self.height,
            "pixel ({x}, {y}) is outside the {}x{} image",
            self.width,
            self.height
        );
        self.linear[y as usize * self.width as usize + x as usize]
    }

    /// The renderer's stage times and counters; `None` for an image that was not rendered
    /// ([`Image::from_linear`], [`Image::read`]).
    pub fn stats(&self) -> Option<&Stats> {
        self.stats.as_ref()
    }

    /// Exposure in EV that [`Image::to_srgb8`] and a PNG apply (radiance × 2^exposure).
    pub fn exposure(&self) -> f32 {
        self.exposure
    }

    /// Tone map that [`Image::to_srgb8`] and a PNG apply after the exposure.
    pub fn tonemap(&self) -> Tonemap {
        self.tonemap
    }

    /// The same pixels, displayed with another exposure (EV) and tone map.
    ///
    /// # Errors
    /// A non-finite exposure.
    pub fn with_tone_mapping(self, exposure: f32, tonemap: Tonemap) -> Result<Image> {
        if !exposure.is_finite() {
            return Err(Error::invalid(format!(
                "exposure {exposure} must be finite"
            )));
        }
        Ok(Image {
            exposure,
            tonemap,
            ..self
        })
    }

    /// Display pixels, row-major 8-bit sRGB RGB (3 bytes a pixel): exposure, tone map, sRGB
    /// curve, quantised — the resolve `specula render` runs, so these are the bytes of the
    /// PNG [`Image::write`] writes.
    pub fn to_srgb8(&self) -> Vec<u8> {
        crate::resolve::resolve(&self.tile_major(), self.exposure, self.tonemap)
    }

    /// Write the image, in the format its extension names: `.png` (8-bit sRGB,
    /// [`Image::to_srgb8`]) or `.exr` (linear f32 RGB, the pixels as they are). The file
    /// is written to a temporary file and renamed, so a failed write leaves no half file.
    ///
    /// # Errors
    /// Another extension, a missing directory, an unwritable file.
    pub fn write(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        match Format::from_path(path)? {
            Format::Png => output::write_png_rgb8(path, self.width, self.height, &self.to_srgb8()),
            Format::Exr => output::write_exr(path, self.width, self.height, &self.linear),
        }
    }

    /// The pixels in the renderer's tile-major frame layout, for the resolve the CLI runs.
    fn tile_major(&self) -> Frame {
        let grid = Grid::new(self.width, self.height);
        let mut color = vec![Vec3::ZERO; grid.tiles() * TILE_PIXELS];
        let w = self.width as usize;
        color
            .par_chunks_mut(TILE_PIXELS)
            .enumerate()
            .for_each(|(t, tile)| {
                let r = grid.rect(t);
                for y in r.y0..r.y1 {
                    let src = &self.linear[y as usize * w..][r.x0 as usize..r.x1 as usize];
                    let dst = ((y - r.y0) * TILE) as usize;
                    tile[dst..dst + src.len()].copy_from_slice(src);
                }
            });
        Frame {
            width: self.width,
            height: self.height,
            grid,
            color,
            ids: Vec::new(),
            encoded: None,
        }
    }
}

/// Compare `test` against `reference`: RMSE, PSNR and relMSE on the linear pixels, FLIP on
/// both tone mapped the same way (see [`Metrics`]; `specula compare` prints the same).
///
/// ```
/// use specula::{Image, Vec3, compare};
/// let reference = Image::from_linear(8, 8, vec![Vec3::splat(0.5); 64])?;
/// assert_eq!(compare(&reference, &reference)?.rmse, 0.0);
/// let mut px = reference.linear().to_vec();
/// px[27] = Vec3::new(4.0, 0.0, 0.0);
/// let m = compare(&reference, &Image::from_linear(8, 8, px)?)?;
/// assert!(m.rmse > 0.0 && m.flip_mean > 0.0);
/// # Ok::<(), specula::Error>(())
/// ```
///
/// # Errors
/// Images of different sizes, a non-finite value in either.
pub fn compare(reference: &Image, test: &Image) -> Result<Metrics> {
    let (rw, rh, tw, th) = (reference.width, reference.height, test.width, test.height);
    if (rw, rh) != (tw, th) {
        return Err(Error::invalid(format!(
            "compare: the test image is {tw}x{th} but the reference is {rw}x{rh}"
        )));
    }
    crate::compare::compare(&reference.linear, &test.linear, rw, rh).map(|(m, _)| m)
}
