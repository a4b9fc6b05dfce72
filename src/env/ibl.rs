//! Prepared image lighting, as data: the settings that shape it, the cubes and tables it is
//! made of, and [`Ibl`] with its lookups — cube samples, prefiltered specular, irradiance,
//! DFG, each as an 8-lane function next to its scalar f32 twin and its f64 oracle.
//!
//! Takes: the pieces built by [`super::prepare`] (or read back by [`super::cache`]).
//! Produces: the lookups the split-sum shader (`shade::ibl`), the path tracer (the cleaned
//! equirect) and the GPU packing read. This file computes nothing expensive and calls
//! neither the cache nor the builders, so both depend on it and not the other way round.
//!
//! [`Ibl`] holds the cleaned full resolution equirect for the path tracer, the radiance cube
//! with mips, the prefiltered specular levels, SH9 and optionally an irradiance cube, and
//! the DFG table.
//!
//! Background: the equirectangular map itself, bilinear — exactly what the path tracer
//! sees. (It was the cube's mip 0 at first; the cube's area-averaged conversion blurs a
//! sharp bright window, which made the background the largest error against the reference:
//! on `spheres` IBL-only, 384×216, RMSE 1.47 came mostly from background pixels.)
//!
//! A uniform environment (`EnvSource::Color`) builds no cube: prefiltered radiance is the
//! constant, irradiance is exactly π·L, and only the DFG table is computed.

use super::EnvMap;
use super::cubemap::{CubeMips, Rgba32f};
use super::dfg::DfgLut;
use super::sh::Sh9;
use crate::error::{Error, Result};
use crate::scene::{EnvSource, Environment, Geometry, IblDirection};
use crate::simd::{F8, V3x8, splat};
use glam::{DVec3, Vec3};

/// The stored cube texel format (chosen by measurement, see [`super::cubemap`]).
pub type CubeTexel = Rgba32f;

/// Samples per DFG table texel (Hammersley, deterministic).
pub const DFG_SAMPLES: u32 = 1024;

/// Largest radiance cube face accepted.
pub const MAX_FACE: u32 = 2048;

/// How diffuse irradiance is represented.
#[derive(Clone, Debug, PartialEq)]
pub enum DiffuseMode {
    /// Order-2 spherical harmonics (9 coefficients per channel).
    Sh9,
    /// An irradiance cubemap of `irradiance_face_size` (exact cosine convolution).
    Cubemap,
}

/// `--ibl-diffuse sh9|cubemap`. Written out rather than derived: the derive would show the
/// variants' doc comments in `--help`.
impl clap::ValueEnum for DiffuseMode {
    fn value_variants<'a>() -> &'a [Self] {
        &[Self::Sh9, Self::Cubemap]
    }
    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(match self {
            Self::Sh9 => "sh9",
            Self::Cubemap => "cubemap",
        }))
    }
}

/// The quality knobs of image lighting.
#[derive(Clone, Debug, PartialEq)]
pub struct IblSettings {
    /// Radiance cube face size (power of two).
    pub face_size: u32,
    /// Prefiltered specular levels: level m is roughness m/(N−1).
    pub specular_mips: u32,
    /// GGX samples per prefiltered texel (filtered importance sampling).
    pub prefilter_samples: u32,
    pub diffuse: DiffuseMode,
    /// Irradiance cube face size (power of two), used when `diffuse` is `Cubemap`.
    pub irradiance_face_size: u32,
    /// DFG table size (lut_size² texels over n·v × roughness).
    pub lut_size: u32,
    /// Multiple-scattering energy compensation on the specular.
    pub multiscatter: bool,
    /// The specular geometry term the DFG table — and with it the split sum's specular
    /// albedo, its diffuse weight and the multiscatter compensation — is integrated for.
    /// It must be the scene's ([`crate::scene::Scene::geometry`]): the CLI, the library API,
    /// the viewer and the benchmark set it from the scene; set it yourself only when
    /// preparing an [`Ibl`] directly. The prefiltered radiance does not depend on it
    /// (see [`super::prefilter`]); the cache key does.
    pub geometry: Geometry,
    /// Where the split sum reads the prefiltered radiance: the scene's
    /// ([`crate::scene::Scene::ibl_direction`]), set by the same callers as `geometry`. A
    /// shading choice: the prepared data and the cache key do not depend on it.
    pub direction: IblDirection,
    /// The map's brightest compact regions taken out of the prefiltered specular and shaded
    /// as this many area lights with the exact BRDF ([`super::lights`]); 0: off. Changes
    /// the prepared specular cube (and the cache key).
    pub bright_lights: u32,
}

impl Default for IblSettings {
    /// 128² faces: 512 texels around the horizon, the shared maps' own resolution (a larger
    /// cube only interpolates). 6 specular levels: roughness steps of 0.2, level sizes
    /// 128..4. 1024 samples with filtered importance sampling: FIS's over-blur bias shrinks
    /// with the count (measured vs brute force on studio: worst 0.3 at 256, 0.16 at 1024,
    /// 0.06 at 8192); the result is cached, so the extra build time is paid once.
    /// Diffuse from the 32² irradiance cube, not SH9: SH9 rings near small bright lights (up
    /// to 9% of the peak on studio). Measured on `spheres` (IBL only, 384×216, vs the
    /// 256-spp reference at pixel centres): FLIP mean 0.096 with SH9, 0.065 with the cube,
    /// for +7% instructions per frame (631 M → 674 M at 1080p). 64² DFG: the table is smooth, bilinear
    /// error ≪ 1% away from grazing n·v. Multiscatter off (see below); with it on, rough
    /// metals keep the ~40–70% of their energy single scattering loses (F0 = 1, roughness 1).
    fn default() -> Self {
        Self {
            face_size: 128,
            specular_mips: 6,
            prefilter_samples: 1024,
            diffuse: DiffuseMode::Cubemap,
            irradiance_face_size: 32,
            lut_size: 64,
            // Off by default: the compensation adds the energy of multiple microfacet
            // bounces, which the single-scattering BRDF of the path-traced reference does
            // not have. Measured on `spheres` (IBL only, 384×216): with it, rough metals
            // render up to 3× brighter than the reference (E_ss = 0.31 at roughness 1,
            // n·v = 1, k = α/2) and relMSE rises from 0.10 to 0.25. On: the furnace-exact look.
            multiscatter: false,
            geometry: Geometry::SchlickGgx,
            direction: IblDirection::Dominant,
            bright_lights: 0,
        }
    }
}

impl IblSettings {
    /// The default settings with the DFG table built for geometry term `g`.
    pub fn for_geometry(g: Geometry) -> Self {
        Self {
            geometry: g,
            ..Self::default()
        }
    }
}

impl IblSettings {
    /// Refuse settings the builders cannot honour (one-line errors naming the setting).
    pub fn validate(&self) -> Result<()> {
        let pow2 = |name: &str, v: u32, max: u32| {
            if v == 0 || !v.is_power_of_two() || v > max {
                Err(Error::invalid(format!(
                    "ibl {name} = {v} must be a power of two in 1..={max}"
                )))
            } else {
                Ok(())
            }
        };
        pow2("face_size", self.face_size, MAX_FACE)?;
        pow2("irradiance_face_size", self.irradiance_face_size, 256)?;
        if !(1..=16).contains(&self.specular_mips) {
            return Err(Error::invalid(format!(
                "ibl specular_mips = {} must be in 1..=16",
                self.specular_mips
            )));
        }
        if !(1..=65536).contains(&self.prefilter_samples) {
            return Err(Error::invalid(format!(
                "ibl prefilter_samples = {} must be in 1..=65536",
                self.prefilter_samples
            )));
        }
        if self.bright_lights > super::lights::MAX_LIGHTS {
            return Err(Error::invalid(format!(
                "ibl bright_lights = {} must be at most {}",
                self.bright_lights,
                super::lights::MAX_LIGHTS
            )));
        }
        if !(2..=1024).contains(&self.lut_size) {
            return Err(Error::invalid(format!(
                "ibl lut_size = {} must be in 2..=1024",
                self.lut_size
            )));
        }
        Ok(())
    }
}

/// The cubes derived from a (non-uniform) map.
#[derive(Clone, Debug, PartialEq)]
pub struct IblCubes {
    /// Radiance, mip 0 of `face_size` down to 1×1 (background and filtered importance sampling).
    pub radiance: CubeMips<CubeTexel>,
    /// Prefiltered specular, `specular_mips` levels.
    pub specular: CubeMips<CubeTexel>,
    /// Irradiance cube (only with [`DiffuseMode::Cubemap`]).
    pub irradiance: Option<CubeMips<CubeTexel>>,
}

/// Everything image lighting needs that is not the env map itself (what the cache stores).
#[derive(Clone, Debug, PartialEq)]
pub struct IblData {
    /// `None` for a uniform environment.
    pub cubes: Option<IblCubes>,
    pub sh: Sh9,
    pub lut: DfgLut,
}

/// The map as filtered importance sampling reads it: bright regions as lights, the rest as
/// a radiance cube ([`Ibl::fis_split`]).
pub struct FisSplit {
    /// `None` when no light was split off: the map's own [`IblCubes::radiance`].
    pub radiance: Option<CubeMips<CubeTexel>>,
    pub lights: Vec<super::lights::CapLight>,
}

/// Prepared image lighting for one environment.
pub struct Ibl {
    env: EnvMap,
    settings: IblSettings,
    data: IblData,
    /// The constant radiance when the environment is uniform.
    uniform: Option<Vec3>,
    /// The bright regions taken out of the specular cube (`settings.bright_lights`).
    lights: Vec<super::lights::CapLight>,
    /// Filtered importance sampling's split of the map ([`Self::fis_split`]), built on
    /// first use (not cached on disk, so the cache format is unchanged).
    fis_split: std::sync::OnceLock<Option<FisSplit>>,
}

impl Ibl {
    /// Assemble prepared parts (the preparation in [`super::prepare`] calls this).
    pub(super) fn from_parts(env: EnvMap, settings: IblSettings, data: IblData) -> Self {
        let uniform = env.is_uniform().then(|| env.texels[0]);
        // Recomputed here rather than cached: one pass over the map per light, and the
        // same function [`IblData::build`] split the map with.
        let lights = super::lights::extract(&env, settings.bright_lights).1;
        Self {
            env,
            settings,
            data,
            uniform,
            lights,
            fis_split: std::sync::OnceLock::new(),
        }
    }

    /// The map split for filtered importance sampling ([`crate::shade::ibl_fis`]): its
    /// `count` brightest regions as cap lights and the radiance cube (face size and mip chain
    /// as [`IblCubes::radiance`]) of the rest. `None` without cubes. Built once, on first
    /// call, for the first `count` asked (one extraction pass over the map and one cube
    /// resampling); with `bright_lights` set the count is that and the lights are
    /// [`Self::lights`].
    pub fn fis_split(&self, count: u32) -> Option<&FisSplit> {
        let face = self.cubes()?.radiance.levels[0].size as usize;
        self.fis_split
            .get_or_init(|| {
                let count = if self.settings.bright_lights > 0 {
                    self.settings.bright_lights
                } else {
                    count
                };
                let (map, lights) = super::lights::extract(&self.env, count);
                let radiance = (!lights.is_empty())
                    .then(|| super::cubemap::radiance_cube::<CubeTexel>(&map, face).1);
                Some(FisSplit { radiance, lights })
            })
            .as_ref()
    }

    /// The cleaned full-resolution equirect (intensity applied, rotation set).
    pub fn env_map(&self) -> &EnvMap {
        &self.env
    }
    /// Change the split sum's lookup direction of a prepared light (a shading choice: no
    /// prepared data depends on it).
    pub fn set_direction(&mut self, d: IblDirection) {
        self.settings.direction = d;
    }
    pub fn settings(&self) -> &IblSettings {
        &self.settings
    }
    pub fn data(&self) -> &IblData {
        &self.data
    }
    pub fn sh(&self) -> &Sh9 {
        &self.data.sh
    }
    pub fn lut(&self) -> &DfgLut {
        &self.data.lut
    }
    pub fn cubes(&self) -> Option<&IblCubes> {
        self.data.cubes.as_ref()
    }
    /// The bright regions shaded as area lights (empty unless `settings.bright_lights`).
    pub fn lights(&self) -> &[super::lights::CapLight] {
        &self.lights
    }

    /// Level of detail in the prefiltered chain for a roughness.
    #[inline]
    fn spec_lod(&self, roughness: f32) -> f32 {
        roughness * (self.settings.specular_mips - 1) as f32
    }

    // ---- radiance cube

    /// Radiance cube lookup along `d` at `lod` (trilinear).
    pub fn sample_cube(&self, d: Vec3, lod: f32) -> Vec3 {
        match (&self.data.cubes, self.uniform) {
            (Some(c), _) => c.radiance.sample(d, lod),
            (None, u) => u.unwrap_or(Vec3::ZERO),
        }
    }
    /// [`Self::sample_cube`], 8 lanes.
    pub fn sample_cube8(&self, d: V3x8, lod: F8) -> V3x8 {
        match (&self.data.cubes, self.uniform) {
            (Some(c), _) => c.radiance.sample8(d, lod),
            (None, u) => V3x8::splat(u.unwrap_or(Vec3::ZERO)),
        }
    }
    /// [`Self::sample_cube`], f64 oracle.
    pub fn sample_cube_f64(&self, d: DVec3, lod: f64) -> DVec3 {
        match (&self.data.cubes, self.uniform) {
            (Some(c), _) => c.radiance.sample_f64(d, lod),
            (None, u) => u.unwrap_or(Vec3::ZERO).as_dvec3(),
        }
    }

    // ---- background

    /// Radiance seen along `d` (radiance cube mip 0, bilinear).
    pub fn background(&self, d: Vec3) -> Vec3 {
        self.env.radiance(d)
    }
    /// [`Self::background`], 8 lanes.
    pub fn background8(&self, d: V3x8) -> V3x8 {
        self.env.radiance8(d)
    }
    /// [`Self::background`], f64 oracle.
    pub fn background_f64(&self, d: DVec3) -> DVec3 {
        self.env.radiance_f64(d)
    }

    // ---- prefiltered specular

    /// Prefiltered radiance along reflection vector `r` for a perceptual roughness.
    pub fn specular(&self, r: Vec3, roughness: f32) -> Vec3 {
        match (&self.data.cubes, self.uniform) {
            (Some(c), _) => c.specular.sample(r, self.spec_lod(roughness)),
            (None, u) => u.unwrap_or(Vec3::ZERO),
        }
    }
    /// [`Self::specular`], 8 lanes.
    pub fn specular8(&self, r: V3x8, roughness: F8) -> V3x8 {
        match (&self.data.cubes, self.uniform) {
            (Some(c), _) => c.specular.sample8(
                r,
                roughness * splat((self.settings.specular_mips - 1) as f32),
            ),
            (None, u) => V3x8::splat(u.unwrap_or(Vec3::ZERO)),
        }
    }
    /// [`Self::specular`], f64 oracle.
    pub fn specular_f64(&self, r: DVec3, roughness: f64) -> DVec3 {
        match (&self.data.cubes, self.uniform) {
            (Some(c), _) => c
                .specular
                .sample_f64(r, roughness * (self.settings.specular_mips - 1) as f64),
            (None, u) => u.unwrap_or(Vec3::ZERO).as_dvec3(),
        }
    }

    // ---- irradiance

    /// Irradiance E(n) (so Lambert albedo c reflects c·E/π).
    pub fn irradiance(&self, n: Vec3) -> Vec3 {
        if let Some(u) = self.uniform {
            return u * std::f32::consts::PI;
        }
        match self.data.cubes.as_ref().and_then(|c| c.irradiance.as_ref()) {
            Some(irr) => irr.sample(n, 0.0),
            None => self.data.sh.irradiance(n),
        }
    }
    /// [`Self::irradiance`], 8 lanes.
    pub fn irradiance8(&self, n: V3x8) -> V3x8 {
        if let Some(u) = self.uniform {
            return V3x8::splat(u * std::f32::consts::PI);
        }
        match self.data.cubes.as_ref().and_then(|c| c.irradiance.as_ref()) {
            Some(irr) => irr.sample_level8(n, 0),
            None => self.data.sh.irradiance8(n),
        }
    }
    /// [`Self::irradiance`], f64 oracle.
    pub fn irradiance_f64(&self, n: DVec3) -> DVec3 {
        if let Some(u) = self.uniform {
            return u.as_dvec3() * std::f64::consts::PI;
        }
        match self.data.cubes.as_ref().and_then(|c| c.irradiance.as_ref()) {
            Some(irr) => irr.sample_f64(n, 0.0),
            None => self.data.sh.irradiance_f64(n),
        }
    }

    // ---- DFG

    /// (A, B) of the split sum at (n·v, roughness).
    pub fn dfg(&self, nv: f32, roughness: f32) -> (f32, f32) {
        self.data.lut.lookup(nv, roughness)
    }
    /// [`Self::dfg`], 8 lanes.
    pub fn dfg8(&self, nv: F8, roughness: F8) -> (F8, F8) {
        self.data.lut.lookup8(nv, roughness)
    }
    /// [`Self::dfg`], f64 oracle.
    pub fn dfg_f64(&self, nv: f64, roughness: f64) -> (f64, f64) {
        self.data.lut.lookup_f64(nv, roughness)
    }
}

/// Shorthand for tests and tools: the IBL of an environment given by source.
pub fn environment(source: EnvSource, intensity: f32, rotation_y: f32) -> Environment {
    Environment {
        source,
        intensity,
        rotation_y,
        background: true,
        lighting: true,
    }
}
